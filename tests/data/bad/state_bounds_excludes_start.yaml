vehicle: paper-auv
final_state: {x: 5}
state_bounds: {z: [0.5, 40]}
