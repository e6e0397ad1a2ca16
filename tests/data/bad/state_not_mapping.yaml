vehicle: paper-auv
final_state: [5, 3]
