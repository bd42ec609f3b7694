# A rotor lost: rotor 1 of drone 3 of configs/rectangle_4.yaml (the drone nearest the CG) gives
# no thrust from t = 8 s; the allocator learns of it 0.1 s later. Only the qp uses that: it
# pins the dead rotor to 0 and re-plans around it. Measured (ct-pin compare, 30 s, every
# allocator with the feedforward thrust law): pinv and weighted_pinv (uninformed, clipped) fly
# off and leave the tracking envelope by t = 10.05 s; qp completes 1.2 cm from the goal (settled
# at 18 s), tilt under 5 deg, no rotor clipped. Compare with:
#   ct-pin compare configs/allocation/rotor_lost.yaml
base: ../rectangle_4.yaml
name: rotor_lost
controller:
  thrust_law: feedforward
allocator:
  type: qp
faults:
  - {kind: rotor_effectiveness, at: 8.0, drone: 3, rotor: 1, effectiveness: 0.0}
fault_detection:
  inform_allocator: true
  delay: 0.1
