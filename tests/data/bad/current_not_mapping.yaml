vehicle: paper-auv
final_state: {x: 5}
current: 0.3
