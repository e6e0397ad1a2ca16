# yaml-language-server: $schema=schema/vehicle.schema.json
# A second, made-up vehicle that exercises every term of the model: off-centre gravity,
# a product of inertia, rotational added mass, linear and quadratic damping, slightly
# negative buoyancy and asymmetric thrust bounds. Not from the paper.
name: survey-auv
mass: 80.0
buoyancy: 779.0                      # N, W - B = 5.8 N (slightly heavy)
inertia: [[4.0, 0, 0.1], [0, 6.0, 0], [0.1, 0, 6.5]]
center_of_gravity: [0.002, 0, 0.02]
center_of_buoyancy: [0, 0, 0]
added_mass: [-20, -40, -45, -1, -3, -3]
damping_linear: [-10, -20, -20, -20, -30, -30]
damping_quadratic: [-80, -120, -120, -50, -80, -80]
thrust_min: [-30, -15, -25, -3, -4, -4]
thrust_max: [40, 15, 25, 3, 4, 4]
