vehicle: thruster_both_forms_vehicle.yaml
final_state: {x: 5}
