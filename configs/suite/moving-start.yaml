# yaml-language-server: $schema=../schema/mission.schema.json
# Start at 0.3 m/s surge; end 8 m ahead, 4 m to port, heading -1 rad, at rest.
name: suite-moving-start
vehicle: paper-auv
initial_state: {u: 0.3}
final_state: {x: 8, y: -4, psi: -1.0}
