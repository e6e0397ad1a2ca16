vehicle: mass_string_vehicle.yaml
final_state: {x: 5, y: 3}
