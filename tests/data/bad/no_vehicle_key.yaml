final_state: {x: 5}
