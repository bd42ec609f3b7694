# Upper rotor bound binding: the plate of urdf/shapes/plate_corner_4.yaml with rotors of at
# most 4.6 N. The weighted pseudo-inverse asks 4.88 N of drone 3's rotors at hover (an LP over
# all 16 rotors needs only 3.94 N): clipped, it flies with a rotor at its bound in every step;
# the qp plans within the bounds. Compare with:
#   ct-pin compare configs/allocation/upper_bound.yaml
base: ../heavy_offset.yaml
name: upper_bound
urdf: ../../urdf/plate_corner_4.urdf
rotors:
  thrust_min: 0.0
  thrust_max: 4.6
allocator:
  type: qp
