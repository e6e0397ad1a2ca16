# yaml-language-server: $schema=schema/mission.schema.json
# Dive 1.5 m while moving 4 m ahead and turning 0.5 rad, rest to rest (survey-auv).
name: survey-dive-turn
vehicle: survey_auv.yaml
initial_state: {}
final_state: {x: 4, z: 1.5, psi: 0.5}
nlp: {}
stpp: {switches: 3}
