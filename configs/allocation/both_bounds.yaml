# Both rotor bounds binding: the plate of urdf/shapes/plate_corner_4.yaml (1.5 kg, CG 0.25 m
# toward drone 3) with rotors that cannot idle below 2.3 N nor push above 6 N. At hover the
# weighted pseudo-inverse asks 1.86 N of the drone far from the CG (below the box); the qp
# keeps it up, which loads the others, and plans on both bounds in every step. (Its margin box,
# 0.46 N above 2.3 N and 0.54 N below 6 N, each side derived on its own, is a little too tight
# to hold level hover exactly: the plan there is best_effort, 0.06 N m of moment short.)
# Measured (ct-pin compare, 30 s): pinv and clipped weighted_pinv tip over within 1.2 s; qp
# completes 18 um from the goal, tilt under 5 deg, a rotor clipped in 0.4 % of the steps.
# Compare with:
#   ct-pin compare configs/allocation/both_bounds.yaml
base: ../heavy_offset.yaml
name: both_bounds
urdf: ../../urdf/plate_corner_4.urdf
rotors:
  thrust_min: 2.3
  thrust_max: 6.0
allocator:
  type: qp
