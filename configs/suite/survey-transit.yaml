# yaml-language-server: $schema=../schema/mission.schema.json
# survey-auv: a long diagonal transit, 25 m ahead and 10 m to starboard.
name: suite-survey-transit
vehicle: ../survey_auv.yaml
final_state: {x: 25, y: 10}
