vehicle: paper-auv
final_state: {x: 5}
stpp: {switches: 0}
