vehicle: paper-auv
final_state: {x: 5}
waypoints:
  - {psi: 0.5, within: 0.5}
