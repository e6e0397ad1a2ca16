vehicle: paper-auv
final_state: {x: 5}
objective: {time: 0, energy: 0}
