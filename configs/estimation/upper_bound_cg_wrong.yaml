# The QP with the belief estimated where its bounds bind: configs/allocation/upper_bound.yaml
# (rotors of at most 4.6 N, the plate's CG 0.25 m toward a corner) with the CG believed 10 cm
# off in x. Believed wrong, the qp plans about the wrong CG and a rotor is clipped in every
# step. Each drone estimates the payload from its own F/T reading (like_me law) and the mean is
# fed back: the qp's grasp matrix and margins are rebuilt for it (docs/estimation.md,
# "The QP with the belief fed back"). No excitation manoeuvre: the transfer excites enough.
#   python benchmarks/estimation_study.py --qp-only
base: ../allocation/upper_bound.yaml
name: estimation_upper_bound_cg_wrong
rates:
  log_hz: 100
belief:
  payload_mass: 0.0
  cg_error: [0.1, 0.0, 0.0]
estimation:
  type: decentralised
  law: like_me
  parameters: mass_cg_xy
  rate_hz: 2         # solve and feed back every 0.5 s (the feedback's cost; docs/estimation.md section 6)
  sample_hz: 100     # a sample every 10th control step (the bank's cost; docs/estimation.md section 6)
  feed_back: true
