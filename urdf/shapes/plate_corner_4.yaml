# A 0.6 m x 0.4 m plate of 1.5 kg carried by four drones at its corners, its CG 0.25 m from the
# centre toward the corner of drone 3: one drone carries most of the weight (docs/allocation.md,
# the named cases in configs/allocation/).
# Regenerate: ct-pin make-urdf --from-yaml urdf/shapes/plate_corner_4.yaml --out urdf/plate_corner_4.urdf
name: plate_corner_4
preset: rectangle
size: [0.6, 0.4]        # m
thickness: 0.01         # m
mass: 1.5               # kg
cg: [0.208, 0.139, 0.0] # m, from the geometric centre: 0.25 m toward (0.3, 0.2)
mounts: vertices
drones: 4
drone: {type: hector}
