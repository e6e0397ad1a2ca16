vehicle: paper-auv
final_state: {x: 5}
state_bounds: {depth: [0, 10]}
