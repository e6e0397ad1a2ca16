vehicle: paper-auv
final_state: {x: 5, y: 3}
current:
  file: small.nc
  variables: {east: water_east}
