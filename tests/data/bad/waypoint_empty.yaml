vehicle: paper-auv
final_state: {x: 5}
waypoints:
  - {x: 2}
  - {within: 0.5}
