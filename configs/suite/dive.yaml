# yaml-language-server: $schema=../schema/mission.schema.json
# Dive 8 m while moving 10 m ahead.
name: suite-dive
vehicle: paper-auv
final_state: {x: 10, z: 8}
