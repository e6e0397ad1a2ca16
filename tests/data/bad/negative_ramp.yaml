vehicle: paper-auv
final_state: {x: 5}
stpp: {ramp: -0.5}
