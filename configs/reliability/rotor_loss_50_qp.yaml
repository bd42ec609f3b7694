# Drone 1's rotor 1 loses half its thrust at t = 8 s; the QP allocator learns of it 0.1 s later
# and re-allocates around the weakened rotor.
base: ../paper_triangle_tuned.yaml
name: rotor_loss_50_qp
controller:
  thrust_law: feedforward
allocator:
  type: qp
faults:
  - {kind: rotor_effectiveness, at: 8.0, drone: 1, rotor: 1, effectiveness: 0.5}
fault_detection:
  inform_allocator: true
  delay: 0.1
