vehicle: paper-auv
final_state: {x: 5, y: 3, z: 2}
seabed: {file: small.nc, altitude: 2}
