name: bad-start
vehicle: paper-auv
final_state: {x: 5, y: 3}
nlp:
  starts: [line, tilt]
