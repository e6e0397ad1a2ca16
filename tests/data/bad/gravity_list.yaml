vehicle: gravity_list_vehicle.yaml
final_state: {x: 5, y: 3}
