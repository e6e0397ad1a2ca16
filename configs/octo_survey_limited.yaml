# yaml-language-server: $schema=schema/mission.schema.json
# A survey leg on the 8-thruster vehicle (configs/octo_auv.yaml) that must stay between
# 0.5 m below the surface and 20 m: from 2 m depth, 8 m ahead, 3 m aside and down to
# 4 m, with roll and pitch within +-0.3 rad.
name: octo-survey-limited
vehicle: octo_auv.yaml
initial_state: {z: 2}
final_state: {x: 8, y: 3, z: 4}
state_bounds:
  z: [0.5, 20]
  phi: [-0.3, 0.3]
  theta: [-0.3, 0.3]
