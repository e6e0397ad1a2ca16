vehicle: paper-auv
final_state: {x: .nan}
