vehicle: paper-auv
final_state: {x: 5, y: 3}
keep_out:
  - {x: 2, y: 1}
