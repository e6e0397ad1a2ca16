# yaml-language-server: $schema=schema/mission.schema.json
# The survey leg of configs/octo_survey_limited.yaml flown for the least energy in at
# most 20 s (docs/model.md section 4): objective energy, final time bounded.
name: octo-survey-energy
vehicle: octo_auv.yaml
initial_state: {z: 2}
final_state: {x: 8, y: 3, z: 4}
state_bounds:
  z: [0.5, 20]
  phi: [-0.3, 0.3]
  theta: [-0.3, 0.3]
objective: energy
final_time: [null, 20]
