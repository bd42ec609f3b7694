# The 0.6 m x 0.4 m plate of rectangle_4 (1 kg, CG offset as rectangle_4's) carried by two kinds
# of drone: 1 kg drones with 0.12 m arms at two opposite corners (drones 1 and 3) and 1.6 kg
# drones with 0.15 m arms at the other two (drones 2 and 4). The heavier drones' rotors carry
# their own weight first (configs/allocation/mixed_drones.yaml).
# Regenerate: ct-pin make-urdf --from-yaml urdf/shapes/mixed_4.yaml --out urdf/mixed_4.urdf
name: mixed_4
preset: rectangle
size: [0.6, 0.4]        # m
thickness: 0.01         # m
mass: 1.0               # kg
cg: [0.05, 0.02, 0.0]   # m, from the geometric centre
mounts: vertices
drones: 4
drone:
  - {type: hector}
  - {type: hector, mass: 1.6, arm_length: 0.15}
  - {type: hector}
  - {type: hector, mass: 1.6, arm_length: 0.15}
