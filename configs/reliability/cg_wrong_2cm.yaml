# The controllers believe the payload CG 2 cm off its true place (along +x); the plant uses the URDF.
base: ../paper_triangle_tuned.yaml
name: cg_wrong_2cm
controller:
  thrust_law: feedforward
belief:
  cg_error: [0.02, 0.0, 0.0]
