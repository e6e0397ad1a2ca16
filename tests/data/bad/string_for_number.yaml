vehicle: paper-auv
final_state: {x: five}
