# A 0.4 m x 0.4 m x 0.2 m box with ballast near its floor: its CG sits below the mount plane.
# The four drones stand on the top face's corners (z = +height/2 of the box frame).
# Regenerate: ct-pin make-urdf --from-yaml urdf/shapes/box_below_4.yaml --out urdf/box_below_4.urdf
name: box_below_4
preset: box
size: [0.4, 0.4]        # m
height: 0.2             # m
mass: 0.3               # kg, the uniform box
point_masses:
  - {mass: 0.5, position: [0.05, 0.03, -0.08]}   # kg, m: ballast near the floor
mounts: vertices        # the top-face corners
drone: {type: hector}
