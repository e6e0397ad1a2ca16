# yaml-language-server: $schema=schema/mission.schema.json
# The paper's vehicle 42 m across a tidal channel (north-west, at 2 m depth), rest to
# rest, in the tidal stream of configs/fields/tidal_channel.nc (longitude/latitude with
# a time axis: 0.5 m/s along the channel, north-east, at full flood at 03:00, slack
# water at 06:00, scripts/make_fields.py), started at full flood.
name: tidal-flood
vehicle: paper_auv.yaml
origin: {lat: 50.80, lon: -1.10}
start_time: "2026-06-21T03:00:00"
initial_state: {z: 2}
final_state: {x: 30, y: -30, z: 2}
current: {file: fields/tidal_channel.nc}
