vehicle: paper-auv
final_state: {x: 5}
nlp: {refine: [400, 100]}
