# Issue 18's target: the tuned preset (feedforward thrust law) with
# the mass believed 30 % high (0.26 kg against 0.2 kg), the CG right,
# flying the excitation manoeuvre (triangle_excitation.yaml) before the transfer. Each drone
# estimates the payload from its own F/T reading (like_me law); the mean of the drones'
# estimates is fed back as the controllers' belief (per_drone_belief: true feeds each drone its
# own; docs/estimation.md section 6). benchmarks/estimation_study.py flies it known, believed
# wrong and estimated.
base: triangle_excitation.yaml
name: estimation_mass_wrong_30
duration: 30.0
rates:
  log_hz: 100
belief:
  payload_mass: 0.26
  cg_error: [0.0, 0.0, 0.0]
estimation:
  type: decentralised
  law: like_me
  parameters: mass_cg_xy
  rate_hz: 2         # solve and feed back every 0.5 s (the feedback's cost; docs/estimation.md section 6)
  sample_hz: 100     # a sample every 10th control step (the bank's cost; docs/estimation.md section 6)
  feed_back: true
