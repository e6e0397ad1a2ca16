vehicle: paper-auv
final_state: {x: 5, y: 3}
current: {x: 0.1, file: small.nc}
