# Drone 1's rotor 1 loses all its thrust at t = 8 s; the allocator is not told (pinv).
base: ../paper_triangle_tuned.yaml
name: rotor_loss_100_pinv
controller:
  thrust_law: feedforward
allocator:
  type: pinv
faults:
  - {kind: rotor_effectiveness, at: 8.0, drone: 1, rotor: 1, effectiveness: 0.0}
