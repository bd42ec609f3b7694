# The paper scenario (tuned preset, feedforward thrust law) with F/T noise 1.0 N / 0.1 N m.
base: ../paper_triangle_tuned.yaml
name: noise_1.0
controller:
  thrust_law: feedforward
sensors:
  force_noise_std: 1.0
  torque_noise_std: 0.1
