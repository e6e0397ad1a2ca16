vehicle: paper-auv
final_stat: {x: 5}
