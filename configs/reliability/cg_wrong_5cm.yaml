# The controllers believe the payload CG 5 cm off its true place (along +x); the plant uses the URDF.
base: ../paper_triangle_tuned.yaml
name: cg_wrong_5cm
controller:
  thrust_law: feedforward
belief:
  cg_error: [0.05, 0.0, 0.0]
