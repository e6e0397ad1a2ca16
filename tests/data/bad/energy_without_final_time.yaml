vehicle: paper-auv
final_state: {x: 5}
objective: energy
