# One drone of four lost: drone 3 of configs/rectangle_4.yaml (the drone nearest the CG) gives
# no thrust from t = 8 s (its 1 kg stays attached); the allocator learns of it 0.1 s later.
# Statically four can lose one: the LP over the 12 live rotors holds level hover with a largest
# thrust of 5.85 N of 8 N (27 % headroom), where the paper triangle's two drones left, on one
# line, hold no hover at all (configs/reliability/drone_lost_qp.yaml). That hover idles drone 1
# (the lost drone's diagonal neighbour: all four rotors at 0 N; drones 2 and 4 carry 22 N each),
# so the drones carry far from equal shares and the hover has no room below drone 1's rotors.
# What the case needs beyond rectangle_4 (docs/allocation.md, "The named cases"):
# - controller.fl_inputs: feedback. With the paper's reading each drone's FL takes its demand in
#   world axes: tilted, a share of -6..+11 N leaks into the lateral inputs (f_s = 0.32 N) and
#   drones 2 and 4 command a tilt with the fall; and a planned torque of 0.44 N m costs drones 2
#   and 4 a 0.22 rad attitude error that all drones share.
# - allocator.margin: 0. The margins derived for the intact hover (1.73 N above, 1.82 N below)
#   keep drone 1 at >= 7.3 N, and the qp's plan is 1.2 N m of roll short after the loss.
# - controller.gains kp_eta, kd_eta: the object's attitude loop of eq. 18 (0.1 N m/rad in
#   rectangle_4) moves thrust between drones, the authority drone 1 at its lower bound lacks.
# - controller.saturation: keep_collective: drone 1's clipped torque demand no longer raises
#   its collective (7.3 -> 13 N within 0.12 s, in the direction of the fall).
# Measured (ct-pin compare, 30 s): qp completes 0.9 mm from the goal, max tilt 0.17 rad;
# pinv and weighted_pinv tip (docs/allocation.md). Compare with:
#   ct-pin compare configs/allocation/drone_lost_four.yaml
base: ../rectangle_4.yaml
name: drone_lost_four
controller:
  thrust_law: feedforward
  fl_inputs: feedback
  saturation: keep_collective
  gains:
    kp_eta: [3.0, 3.0, 0.01]
    kd_eta: [2.0, 2.0, 0.001]
allocator:
  type: qp
  margin: 0.0
faults:
  - {kind: drone_lost, at: 8.0, drone: 3}
fault_detection:
  inform_allocator: true
  delay: 0.1
