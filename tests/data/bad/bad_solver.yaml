vehicle: paper-auv
final_state: {x: 5}
nlp: {solver: snopt}
