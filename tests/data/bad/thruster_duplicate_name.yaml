vehicle: thruster_duplicate_name_vehicle.yaml
final_state: {x: 5}
