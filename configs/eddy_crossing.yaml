# yaml-language-server: $schema=schema/mission.schema.json
# The paper's vehicle 60 m north at 1 m depth, rest to rest, across a Gaussian eddy
# (configs/fields/eddy.nc, scripts/make_fields.py: 0.3 m/s at its fastest, centred
# 30 m north and 8 m east of the start, turning anticlockwise seen from above). The
# current's file is on x/y in metres, in the mission's own frame.
name: eddy-crossing
vehicle: paper_auv.yaml
initial_state: {z: 1}
final_state: {x: 60, z: 1}
current: {file: fields/eddy.nc}
