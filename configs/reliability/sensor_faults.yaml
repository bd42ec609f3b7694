# F/T sensor faults on drone 2: a bias at 5 s, a drift from 10 s, a 1 s dropout at 15 s.
base: ../paper_triangle_tuned.yaml
name: sensor_faults
controller:
  thrust_law: feedforward
faults:
  - {kind: sensor_bias, at: 5.0, drone: 2, force: [0.2, 0.0, 0.1], torque: [0.0, 0.01, 0.0]}
  - {kind: sensor_drift, at: 10.0, drone: 2, force: [0.0, 0.02, 0.0]}
  - {kind: sensor_dropout, at: 15.0, drone: 2, duration: 1.0}
