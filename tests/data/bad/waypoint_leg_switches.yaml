vehicle: paper-auv
final_state: {x: 5}
waypoints:
  - {x: 2}
stpp: {leg_switches: [2, 3, 2]}
