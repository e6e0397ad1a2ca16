vehicle: paper-auv
final_state: {x: 5, y: 3}
keep_out:
  - {x: 5, y: 3.2, radius: 0.5}
