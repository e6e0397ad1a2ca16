# yaml-language-server: $schema=schema/mission.schema.json
# A lawnmower survey on the 8-thruster vehicle (configs/octo_auv.yaml) at 2 m depth:
# four 8 m lanes 3 m apart, through six waypoints, from rest to rest. At the waypoints
# only the position is given: speed, heading and attitude are the plan's to choose.
name: survey-lawnmower
vehicle: octo_auv.yaml
initial_state: {z: 2}
waypoints:
  - {x: 8, y: 0, z: 2}
  - {x: 8, y: 3, z: 2}
  - {x: 0, y: 3, z: 2}
  - {x: 0, y: 6, z: 2}
  - {x: 8, y: 6, z: 2}
  - {x: 8, y: 9, z: 2}
final_state: {x: 0, y: 9, z: 2}
