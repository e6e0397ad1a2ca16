vehicle: both_buoyancies_vehicle.yaml
final_state: {x: 5, y: 3}
