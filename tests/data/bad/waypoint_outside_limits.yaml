vehicle: paper-auv
final_state: {x: 5, z: 1}
state_bounds:
  z: [0, 2]
waypoints:
  - {x: 2, z: 3}
