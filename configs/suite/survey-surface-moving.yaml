# yaml-language-server: $schema=../schema/mission.schema.json
# survey-auv: from 6 m depth at 0.4 m/s surge to 0.5 m depth, 6 m ahead, at rest.
name: suite-survey-surface-moving
vehicle: ../survey_auv.yaml
initial_state: {z: 6, u: 0.4}
final_state: {x: 6, z: 0.5}
