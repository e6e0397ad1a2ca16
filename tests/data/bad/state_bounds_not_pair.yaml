vehicle: paper-auv
final_state: {x: 5}
state_bounds: {theta: 0.6}
