# The paper's Fig. 1: a regular pentagon with a drone at each vertex, CG off the centre.
# Each drone is yawed to face outwards (rotated mounts).
# Regenerate: ct-pin make-urdf --from-yaml urdf/shapes/pentagon_5.yaml --out urdf/pentagon_5.urdf
name: pentagon_5
preset: polygon
sides: 5
radius: 0.3             # m, circumradius
rotation_deg: 90        # first vertex on +y
thickness: 0.01         # m
mass: 0.4               # kg
cg: [0.06, 0.04, 0.0]   # m, from the geometric centre
mounts: vertices
mount_yaw_deg: radial   # each drone's +x points away from the centre
drone: {type: hector}
