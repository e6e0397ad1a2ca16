vehicle: paper-auv
final_state: {x: 5}
speed: 3
