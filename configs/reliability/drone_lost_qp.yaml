# Drone 3 loses all thrust at t = 8 s (its mass stays attached); the QP learns of it 0.1 s later.
base: ../paper_triangle_tuned.yaml
name: drone_lost_qp
controller:
  thrust_law: feedforward
allocator:
  type: qp
faults:
  - {kind: drone_lost, at: 8.0, drone: 3}
fault_detection:
  inform_allocator: true
