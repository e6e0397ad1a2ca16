name: paper-auv
mass: 120.9091
gravity: 9.81
net_buoyancy: 38.0
inertia:
- [6.8, 0, 0]
- [0, 7.2, 0]
- [0, 0, 9.1]
center_of_gravity: [0, 0, 0.000564]
center_of_buoyancy: [0, 0, 0.00081]
added_mass: [-60.45455, -60.45455, -60.45455, 0, 0, 0]
damping_linear: [0, 0, 0, -50, -50, -50]
damping_quadratic: [-150, -150, -150, -100, -100, -100]
thrusters: [{name: a, axis: X, position: [0, 0, 0], min: -1, max: 1}]
