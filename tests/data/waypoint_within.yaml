# Two waypoints on the survey vehicle: one passed within 0.4 m with a heading given,
# one passed through at a given speed (a test mission of the mapped backend).
vehicle: ../../configs/survey_auv.yaml
initial_state: {u: 0.2}
waypoints:
  - {x: 4, y: 1, z: 1, psi: 0.3, within: 0.4}
  - {x: 7, y: 3, u: 0.5}
final_state: {x: 9, y: 4, z: 2}
