# yaml-language-server: $schema=../schema/mission.schema.json
# Move 10 m sideways, rest to rest, heading 0 at both ends.
name: suite-sideways
vehicle: paper-auv
final_state: {y: 10}
