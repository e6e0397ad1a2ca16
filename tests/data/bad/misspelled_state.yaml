vehicle: paper-auv
final_state: {x: 5, thetta: 0.1}
