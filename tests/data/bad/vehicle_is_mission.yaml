vehicle: vehicle_is_mission.yaml
final_state: {x: 5}
