# yaml-language-server: $schema=../schema/mission.schema.json
# A long transit: 40 m ahead, rest to rest.
name: suite-transit-40m
vehicle: paper-auv
final_state: {x: 40}
