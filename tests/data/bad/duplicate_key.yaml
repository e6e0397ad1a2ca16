vehicle: paper-auv
final_state: {x: 5}
final_state: {x: 6}
