# yaml-language-server: $schema=../schema/mission.schema.json
# survey-auv: 8 m ahead, arriving at 0.3 m/s surge (a moving end).
name: suite-survey-moving-end
vehicle: ../survey_auv.yaml
final_state: {x: 8, u: 0.3}
