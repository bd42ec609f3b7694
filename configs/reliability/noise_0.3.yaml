# The paper scenario (tuned preset, feedforward thrust law) with F/T noise 0.3 N / 0.03 N m.
base: ../paper_triangle_tuned.yaml
name: noise_0.3
controller:
  thrust_law: feedforward
sensors:
  force_noise_std: 0.3
  torque_noise_std: 0.03
