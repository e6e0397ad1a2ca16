# yaml-language-server: $schema=schema/mission.schema.json
# The reference mission of Chyba & Haberkorn: 5 m in x and 3 m in y, from rest to rest,
# level. NLP optimum T = 12.441 s (N = 4000, the paper).
name: paper
vehicle: paper_auv.yaml
initial_state: {x: 0, y: 0, z: 0, phi: 0, theta: 0, psi: 0, u: 0, v: 0, w: 0, p: 0, q: 0, r: 0}
final_state: {x: 5, y: 3}           # components left out are 0
nlp: {}
stpp: {}
