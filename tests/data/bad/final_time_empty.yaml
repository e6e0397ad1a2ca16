vehicle: paper-auv
final_state: {x: 5}
final_time: [20, 10]
