vehicle: paper-auv
initial_state: {z: 9}
final_state: {x: 5, y: 3, z: 2}
seabed: {file: bed.nc, altitude: 2}
