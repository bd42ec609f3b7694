# The paper scenario (tuned preset, feedforward thrust law) with F/T noise 0.1 N / 0.01 N m.
base: ../paper_triangle_tuned.yaml
name: noise_0.1
controller:
  thrust_law: feedforward
sensors:
  force_noise_std: 0.1
  torque_noise_std: 0.01
