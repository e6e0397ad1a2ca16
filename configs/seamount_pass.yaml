# yaml-language-server: $schema=schema/mission.schema.json
# The paper's vehicle at 18 m depth from the foot of a seamount to its far side, the
# summit 7 m below the surface between them (configs/fields/seamount.nc, GEBCO-style
# elevation on longitude/latitude). It keeps 3 m above the bottom all the way: over
# the summit, or round its flank.
name: seamount-pass
vehicle: paper_auv.yaml
origin: {lat: 50.80, lon: -1.10}
initial_state: {x: 10, y: 10, z: 18}
final_state: {x: 60, y: 60, z: 18}
seabed: {file: fields/seamount.nc, altitude: 3}
