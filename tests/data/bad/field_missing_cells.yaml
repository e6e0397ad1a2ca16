vehicle: paper-auv
final_state: {x: 5, y: 3}
current: {file: land.nc}
