vehicle: paper-auv
name: café
final_state: {x: 5}
