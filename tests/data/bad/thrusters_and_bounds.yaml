vehicle: thrusters_and_bounds_vehicle.yaml
final_state: {x: 5}
