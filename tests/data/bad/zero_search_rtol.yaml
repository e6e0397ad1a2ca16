vehicle: paper-auv
final_state: {x: 5}
stpp: {search_rtol: 0}
