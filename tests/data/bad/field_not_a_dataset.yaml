vehicle: paper-auv
final_state: {x: 5, y: 3}
current: {file: not_a_dataset.nc}
