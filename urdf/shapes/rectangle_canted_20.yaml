# The rectangle_4 plate (0.6 m x 0.4 m, 0.5 kg, CG off the centre) with every drone canted 20 deg
# inward: each mount is yawed toward the plate's centre (atan2 of the corner's -y, -x) and
# pitched 20 deg about its yawed y axis, so its thrust axis leans 20 deg from the payload's z
# toward the centre. At hover the four inward lateral components cancel in the sum.
# Regenerate: ct-pin make-urdf --from-yaml urdf/shapes/rectangle_canted_20.yaml --out urdf/rectangle_canted_20.urdf
name: rectangle_canted_20
preset: rectangle
size: [0.6, 0.4]        # m
thickness: 0.01         # m
mass: 0.5               # kg
cg: [0.05, 0.02, 0.0]   # m, from the geometric centre
mounts: vertices
drones: 4
drone: {type: hector}
# [roll, pitch, yaw] (deg) per drone, URDF rpy of each mount; corners (-0.3, -0.2), (0.3, -0.2),
# (0.3, 0.2), (-0.3, 0.2) m; yaw = atan2(0.2, 0.3) = 33.690 deg
mount_rpy_deg:
  - [0.0, 20.0, 33.69006752597979]
  - [0.0, 20.0, 146.30993247402021]
  - [0.0, 20.0, -146.30993247402021]
  - [0.0, 20.0, -33.69006752597979]
