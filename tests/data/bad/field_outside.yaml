vehicle: paper-auv
final_state: {x: 500, y: 3}
current: {file: small.nc}
