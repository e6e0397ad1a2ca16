# yaml-language-server: $schema=schema/mission.schema.json
# The BlueROV2 Heavy 12 m along a harbour at 2 m depth, through a row of pilings and
# under the hull of a moored boat, keeping 1 m off the basin's bed
# (configs/fields/harbour.nc, 6 to 10 m deep). Each radius is the obstacle's plus the
# vehicle's half-length (0.23 m): the plan treats the vehicle as a point.
name: pier-pilings
vehicle: bluerov2_heavy.yaml
initial_state: {z: 2}
final_state: {x: 12, z: 2}
state_bounds:
  phi: [-0.3, 0.3]
  theta: [-0.3, 0.3]
seabed: {file: fields/harbour.nc, altitude: 1}
keep_out:
  - {x: 5, y: -1.6, radius: 0.45}
  - {x: 5, y: 0.2, radius: 0.45}
  - {x: 5, y: 2.0, radius: 0.45}
  - {x: 9, y: 0.5, radius: 1.5, z: [null, 2.6]}
