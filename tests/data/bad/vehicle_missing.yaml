vehicle: no_such_vehicle.yaml
final_state: {x: 5}
