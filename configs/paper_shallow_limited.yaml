# yaml-language-server: $schema=schema/mission.schema.json
# A shallow survey leg with state limits (docs/methods.md, "State limits"): 8 m ahead
# and 3 m to the side at 1.5 m depth, never shallower than 0.5 m (z is down), never
# deeper than 3 m, roll and pitch within +-0.3 rad, surge at most 0.45 m/s.
name: paper-shallow-limited
vehicle: paper_auv.yaml
initial_state: {z: 1.5}
final_state: {x: 8, y: 3, z: 1.5}
state_bounds:
  z: [0.5, 3.0]
  phi: [-0.3, 0.3]
  theta: [-0.3, 0.3]
  u: [null, 0.45]
