# yaml-language-server: $schema=../schema/mission.schema.json
# Turn round in place: heading 0 to pi, rest to rest.
name: suite-turn-180
vehicle: paper-auv
final_state: {psi: 3.14159}
