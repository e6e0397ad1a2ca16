vehicle: paper-auv
final_state: {x: 5}
waypoints:
  - {x: 2, radius: 1}
