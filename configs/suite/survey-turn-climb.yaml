# yaml-language-server: $schema=../schema/mission.schema.json
# survey-auv: turn by -2.5 rad while climbing 2 m.
name: suite-survey-turn-climb
vehicle: ../survey_auv.yaml
initial_state: {z: 3}
final_state: {z: 1, psi: -2.5}
