vehicle: inertia_indefinite_vehicle.yaml
final_state: {x: 5, y: 3}
