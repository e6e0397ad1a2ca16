# yaml-language-server: $schema=schema/mission.schema.json
# The survey leg of configs/octo_survey_limited.yaml on half the energy of its
# time-optimal plan (docs/model.md section 4): the least energy with the final time
# fixed at 17.8 s, 10.6 % above the minimum time (README, "Vehicle and mission files").
name: octo-survey-energy
vehicle: octo_auv.yaml
initial_state: {z: 2}
final_state: {x: 8, y: 3, z: 4}
state_bounds:
  z: [0.5, 20]
  phi: [-0.3, 0.3]
  theta: [-0.3, 0.3]
objective: energy
final_time: 17.8
