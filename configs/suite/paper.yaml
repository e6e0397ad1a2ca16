# yaml-language-server: $schema=../schema/mission.schema.json
# The paper's mission (Chyba & Haberkorn): 5 m ahead, 3 m to starboard, rest to rest.
name: suite-paper
vehicle: paper-auv
final_state: {x: 5, y: 3}
