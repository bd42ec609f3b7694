# F/T sensor noise robustness: the tuned paper scenario (30 s to (1, 1, 1)) flown with the FL
# force-torque controller and with the linear baseline (a bilinear map in the FL's place), at
# five noise levels (force and torque noise rise together), four random seeds each.
#
#   ct-pin sweep configs/sweeps/noise_robustness.yaml         # 40 runs of 30 s
#
# Measured 55 s on this 2-core machine with 2 workers while other jobs shared the cores (load
# average 3.7 to 4.4; ~2 s per run); faster on idle cores. Output: runs/sweeps/noise_robustness/.
name: noise_robustness
description: >
  paper_triangle_tuned with Gaussian F/T noise on every force component (std 0 to 32 N) and every
  torque component (std 0 to 3.2 N m), fuzzy (FL FT-FC) versus linear controller, 4 noise seeds.
base: ../paper_triangle_tuned.yaml
grid:
  controller.type: [fuzzy, linear]
  noise:                                  # a linked group: these vary together
    sensors.force_noise_std: [0.0, 2.0, 8.0, 16.0, 32.0]    # N
    sensors.torque_noise_std: [0.0, 0.2, 0.8, 1.6, 3.2]     # N m
random:
  samples: 4
  seed: 2026
  vars:
    seed: {integers: [0, 1000000]}        # the run's seed (the noise realisation)
report:
  group_by: [controller]
