# Issue 18 items 1 and 4 together: the moving CG of moving_mass.yaml with nothing communicated.
# Each drone flies on its own estimate (per_drone_belief: its own object wrench, allocation
# rows, CG lever, share and gains), with the agreement pull of the first 4 s, and each drone's
# estimator forgets a sample only as far as its last estimate mispredicts it
# (forgetting_residual): a sample off by 0.2 N or more (torques over the mounts' 0.30 m lever)
# forgets 0.999, a predicted one nothing. With the constant forgetting of moving_mass.yaml the
# drones' estimates agree on the moved CG and then drift apart, by 0.36 m at 60 s: with the
# moving mass 5 cm or more from its place the drones' difference mode grows while each forgets
# at a constant rate (docs/estimation.md, "Moving CG"). Scaled by the residual, a drone stops
# forgetting once its estimate predicts its readings, and the mode grows by millimetres a
# minute. benchmarks/estimation_study.py --moving-only measures both.
base: moving_mass.yaml
name: estimation_moving_mass_own_belief
estimation:
  per_drone_belief: true
  forgetting_residual: 0.2   # N
