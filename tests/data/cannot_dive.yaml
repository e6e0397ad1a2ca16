# A vehicle whose thrust cannot overcome its 38 N of net buoyancy, asked to end 2 m deeper
# at rest: no plan exists (Ipopt reports local infeasibility).
name: cannot-dive
vehicle:
  name: weak-auv
  mass: 120.9091
  net_buoyancy: 38.0
  inertia: [[6.8, 0, 0], [0, 7.2, 0], [0, 0, 9.1]]
  center_of_gravity: [0, 0, 5.64e-4]
  center_of_buoyancy: [0, 0, 8.1e-4]
  added_mass: [-60.45455, -60.45455, -60.45455, 0, 0, 0]
  damping_linear: [0, 0, 0, -50, -50, -50]
  damping_quadratic: [-150, -150, -150, -100, -100, -100]
  thrust_min: [-2, -2, -2, -0.5, -0.5, -0.5]
  thrust_max: [2, 2, 10, 0.5, 0.5, 0.5]
final_state: {z: 2}
nlp: {nodes: 40}
