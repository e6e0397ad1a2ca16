# yaml-language-server: $schema=schema/mission.schema.json
# The paper's mission (5 m north, 3 m east, rest to rest over ground) in a 0.15 m/s
# current setting east-south-east; "at rest" at both ends means holding station.
name: paper-cross-current
vehicle: paper_auv.yaml
initial_state: {}
final_state: {x: 5, y: 3}
current: {x: -0.05, y: 0.14}
stpp: {switches: 3}
