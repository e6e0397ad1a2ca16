# yaml-language-server: $schema=schema/vehicle.schema.json
# An 8-thruster vehicle: the paper's hull (configs/paper_auv.yaml) driven by four
# horizontal thrusters at the corners, vectored at 45 degrees, and four vertical ones.
# The thruster layout and ranges are made up but plausible (tau = B u, docs/model.md
# section 2); reversed thrust is weaker than forward thrust. Unlike the paper's vehicle
# (38 N), it is trimmed nearly neutral, 2 N positive, as survey vehicles usually are.
name: octo-auv
mass: 120.9091
gravity: 9.81
net_buoyancy: 2.0
inertia: [[6.8, 0, 0], [0, 7.2, 0], [0, 0, 9.1]]
center_of_gravity: [0, 0, 5.64e-4]
center_of_buoyancy: [0, 0, 8.1e-4]
added_mass: [-60.45455, -60.45455, -60.45455, 0, 0, 0]
damping_linear: [0, 0, 0, -50, -50, -50]
damping_quadratic: [-150, -150, -150, -100, -100, -100]
thrusters:
  # horizontal: position (m) and direction in the body frame (x forward, y starboard, z down)
  - {name: h_fs, position: [0.5, 0.3, 0.0], direction: [1, -1, 0], min: -10, max: 15}
  - {name: h_fp, position: [0.5, -0.3, 0.0], direction: [1, 1, 0], min: -10, max: 15}
  - {name: h_as, position: [-0.5, 0.3, 0.0], direction: [1, 1, 0], min: -10, max: 15}
  - {name: h_ap, position: [-0.5, -0.3, 0.0], direction: [1, -1, 0], min: -10, max: 15}
  # vertical: pushing down (+z) when positive
  - {name: v_fs, position: [0.4, 0.25, 0.0], direction: [0, 0, 1], min: -8, max: 15}
  - {name: v_fp, position: [0.4, -0.25, 0.0], direction: [0, 0, 1], min: -8, max: 15}
  - {name: v_as, position: [-0.4, 0.25, 0.0], direction: [0, 0, 1], min: -8, max: 15}
  - {name: v_ap, position: [-0.4, -0.25, 0.0], direction: [0, 0, 1], min: -8, max: 15}
