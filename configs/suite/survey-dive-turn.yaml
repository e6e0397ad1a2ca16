# yaml-language-server: $schema=../schema/mission.schema.json
# survey-auv: dive 1.5 m while moving 4 m ahead and turning 0.5 rad.
name: suite-survey-dive-turn
vehicle: ../survey_auv.yaml
final_state: {x: 4, z: 1.5, psi: 0.5}
