# A 0.6 m x 0.4 m plate carried by four drones at its corners, CG off the centre.
# Regenerate: ct-pin make-urdf --from-yaml urdf/shapes/rectangle_4.yaml --out urdf/rectangle_4.urdf
name: rectangle_4
preset: rectangle
size: [0.6, 0.4]        # m
thickness: 0.01         # m
mass: 0.5               # kg
cg: [0.05, 0.02, 0.0]   # m, from the geometric centre
mounts: vertices
drones: 4
drone: {type: hector}
