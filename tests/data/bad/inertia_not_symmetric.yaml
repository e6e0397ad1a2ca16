vehicle: inertia_not_symmetric_vehicle.yaml
final_state: {x: 5, y: 3}
