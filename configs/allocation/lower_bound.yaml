# Lower rotor bound binding: the plate of urdf/shapes/plate_corner_4.yaml with rotors that
# cannot idle below 2.3 N (8 N at most). The drone far from the CG would have to idle below
# that: the weighted pseudo-inverse asks 1.86 N, is clipped and the payload tips over; the qp
# keeps every rotor above 2.3 N plus its margin and flies. Compare with:
#   ct-pin compare configs/allocation/lower_bound.yaml
base: ../heavy_offset.yaml
name: lower_bound
urdf: ../../urdf/plate_corner_4.urdf
rotors:
  thrust_min: 2.3
  thrust_max: 8.0
allocator:
  type: qp
