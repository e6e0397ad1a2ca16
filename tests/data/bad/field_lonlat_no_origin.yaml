vehicle: paper-auv
final_state: {x: 5, y: 3}
start_time: "2026-06-21T03:00:00"
current: {file: tide.nc}
