# yaml-language-server: $schema=../schema/mission.schema.json
# Surface from 5 m depth while moving 5 m ahead (z is down).
name: suite-surface
vehicle: paper-auv
initial_state: {z: 5}
final_state: {x: 5, z: 0}
