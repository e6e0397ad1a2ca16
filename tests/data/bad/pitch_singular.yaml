vehicle: paper-auv
final_state: {x: 5, theta: 1.5707963267948966}
