vehicle: thruster_zero_direction_vehicle.yaml
final_state: {x: 5}
