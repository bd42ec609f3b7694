# One drone of four lost: drone 3 of configs/rectangle_4.yaml (the drone nearest the CG) gives
# no thrust from t = 8 s (its 1 kg stays attached); the allocator learns of it 0.1 s later.
# Statically four can lose one: the LP over the 12 live rotors holds level hover with a largest
# thrust of 5.85 N of 8 N (27 % headroom), where the paper triangle's two drones left, on one
# line, hold no hover at all (configs/reliability/drone_lost_qp.yaml). The target is that qp
# completes within 5 cm. Measured (ct-pin compare, 30 s): NOT MET yet: every allocator tips
# beyond 60 deg about 0.6 s after the loss (qp, pinv and weighted_pinv alike; the same with the
# allocator informed at once, hovering at the goal, or with 20 N rotors), so it is the drones'
# own loops, not the plan, that lose the attitude. Compare with:
#   ct-pin compare configs/allocation/drone_lost_four.yaml
base: ../rectangle_4.yaml
name: drone_lost_four
controller:
  thrust_law: feedforward
allocator:
  type: qp
faults:
  - {kind: drone_lost, at: 8.0, drone: 3}
fault_detection:
  inform_allocator: true
  delay: 0.1
