vehicle: paper-auv
final_state: {x: 5, y: 3}
origin: {lat: 50.8, lon: -1.1}
start_time: "high tide"
current: {file: tide.nc}
