vehicle: thruster_bad_axis_vehicle.yaml
final_state: {x: 5}
