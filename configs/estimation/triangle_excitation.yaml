# The tuned preset with a wrong belief of the payload (mass 30 % high, CG 10 cm off in x),
# flying the excitation manoeuvre of ct_pin/estimation/excitation.py (excitation_waypoints
# about the start, defaults) before the transfer to the goal, for the payload estimators
# (docs/estimation.md). The feedforward thrust law: under the tuned preset's paper law the
# drones' vertical contact-force errors differ, which biases the decentralised law
# (docs/estimation.md section 2). Logged at the control rate for the offline estimators.
base: ../paper_triangle_tuned.yaml
name: estimation_triangle_excitation
duration: 20.0
rates:
  log_hz: 1000
controller:
  thrust_law: feedforward
belief:
  payload_mass: 0.26
  cg_error: [0.1, 0.0, 0.0]
trajectory:
  kind: min_jerk
  waypoints:
  - position: [0.2, 0.0, 0.0]
    yaw: 0.3
    dwell: 0.0
    duration: 1.5
  - position: [0.0, 0.2, 0.1]
    yaw: -0.3
    dwell: 0.0
    duration: 1.5
  - position: [-0.2, 0.0, 0.0]
    yaw: 0.3
    dwell: 0.0
    duration: 1.5
  - position: [0.0, -0.2, -0.1]
    yaw: -0.3
    dwell: 0.0
    duration: 1.5
  - position: [0.0, 0.0, 0.0]
    yaw: 0.0
    dwell: 1.0
    duration: 1.5
  - position: [1.0, 1.0, 1.0]
    yaw: 0.0
    dwell: 0.0
    duration: 0.0
