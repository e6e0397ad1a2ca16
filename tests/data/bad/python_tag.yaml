vehicle: paper-auv
final_state: {x: !!python/object/apply:os.system ["true"]}
