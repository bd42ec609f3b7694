# Issue 18 item 4, "A moving CG": the paper's triangle with half of its 0.2 kg payload on a rail
# (urdf/moving_mass_triangle.urdf: a 0.1 kg mass on the prismatic joint payload_rail along x).
# The controllers start believing the payload as the URDF places it (the mass at s = 0, the
# paper's CG); the excitation manoeuvre runs, then during the transfer to (1, 1, 1) m the mass
# moves 0.2 m in -x at 4 cm/s, which moves the payload's CG 10 cm at 2 cm/s (the mass is half
# the payload). Each drone estimates the payload from its own F/T reading (like_me law) with a
# forgetting factor, so that its estimate follows the moving CG; the mean of the drones'
# estimates is fed back. benchmarks/estimation_study.py measures the tracking lag
# (docs/estimation.md, "Moving CG").
# The drones fly the odd-symmetric rule base, not the paper's Table 1: the belief's CG moving
# 10 cm in -x flips the sign of each drone's pitch-torque demand (the pseudo-inverse's share of
# the CG moment), and under Table 1 that moves the FL's operating point across its one-sided
# dead zone (force inputs in [-0.5, 0] give no tilt): the integral reference velocity has to
# wind 0.5 f_s / K_f = 0.86 m/s across it, an excursion of 0.29 m after the motion
# (docs/estimation.md, "Moving CG"). The odd table has no dead zone (docs/fuzzy.md).
base: triangle_excitation.yaml
name: estimation_moving_mass
urdf: ../../urdf/moving_mass_triangle.urdf
duration: 30.0
controller:
  fuzzy:
    rules: ../fuzzy/odd_symmetric.yaml   # no dead zone to wind the reference across
rates:
  log_hz: 100
belief:
  payload_mass: 0.0
  cg_error: [0.0, 0.0, 0.0]
payload:
  rail:
    motion: ramp
    distance: -0.2    # m of the mass along the rail: the CG moves half of it
    speed: 0.04       # m/s of the mass: the CG at 2 cm/s
    acceleration: 0.2 # m/s^2
    start: 12.0       # s: the transfer (after the 8.5 s excitation) is under way
estimation:
  type: decentralised
  law: like_me
  parameters: mass_cg_xy
  rate_hz: 10
  forgetting: 0.999   # per sample at 1 kHz: a memory of about 1 s
  feed_back: true
