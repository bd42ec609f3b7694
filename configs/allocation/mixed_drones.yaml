# Mixed drones: the rectangle_4 plate (1 kg) carried by 1 kg drones with 0.12 m arms at two
# opposite corners and 1.6 kg drones with 0.15 m arms at the other two
# (urdf/shapes/mixed_4.yaml), rotors of at most 4.4 N. Each allocator's implied thrusts include
# each drone's own weight: at hover weighted_pinv asks 4.62 N of the heavy drones' rotors, where
# the LP over all 16 rotors needs only 3.89 N (it shifts payload weight to the light drones).
# Measured (ct-pin compare, 30 s, every allocator with the feedforward thrust law): pinv and
# clipped weighted_pinv fly with a rotor at its bound in every step and end 4.1 mm and 12 mm
# from the goal; qp plans within the bounds (a rotor clipped in 9 % of the steps) and ends
# 0.3 mm from it. Compare with:
#   ct-pin compare configs/allocation/mixed_drones.yaml
base: ../rectangle_4.yaml
name: mixed_drones
urdf: ../../urdf/mixed_4.urdf
rotors:
  thrust_min: 0.0
  thrust_max: 4.4
controller:
  thrust_law: feedforward
allocator:
  type: qp
