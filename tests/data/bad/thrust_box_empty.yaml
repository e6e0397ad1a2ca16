vehicle: thrust_box_empty_vehicle.yaml
final_state: {x: 5, y: 3}
