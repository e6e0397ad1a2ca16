vehicle: paper-auv
final_state: {x: 5}
state_bounds: {u: [1, -1]}
