# An irregular L-shaped plate. Four drones hold the vertical leg; a 0.1 kg point mass at the tip
# of the horizontal leg pulls the payload's CG further out: it lies 13 cm outside the convex hull
# of the mounts (the uniform L's centroid alone is already 2 cm outside it).
# Coordinates are the outline's: outer corner at (0, 0), legs along +x and +y.
# Regenerate: ct-pin make-urdf --from-yaml urdf/shapes/l_shape_4.yaml --out urdf/l_shape_4.urdf
name: l_shape_4
preset: L
size: [0.6, 0.6]        # m, outer extent
leg_width: 0.2          # m, both legs
thickness: 0.01         # m
mass: 0.2               # kg, the uniform plate
point_masses:
  - {mass: 0.1, position: [0.55, 0.1, 0.0]}   # kg, m (outline coordinates)
mounts:                 # m (outline coordinates): the corners of the vertical leg
  - [0.0, 0.0]
  - [0.2, 0.0]
  - [0.2, 0.6]
  - [0.0, 0.6]
drone: {type: hector}
