# Drone 1's rotor 1 loses half its thrust at t = 8 s; the allocator is not told (pinv).
base: ../paper_triangle_tuned.yaml
name: rotor_loss_50_pinv
controller:
  thrust_law: feedforward
allocator:
  type: pinv
faults:
  - {kind: rotor_effectiveness, at: 8.0, drone: 1, rotor: 1, effectiveness: 0.5}
