# CG-offset success map: the heavy_offset payload (a 1.5 kg triangle, 0.54 / 0.41 / 0.35 m, three
# drones at its vertices) with its CG moved over a 7 x 7 grid in the payload plane, flown once
# with the pseudo-inverse (pinv, eq. 21-22) and once with the QP allocator.
#
#   ct-pin sweep configs/sweeps/cg_offset_map.yaml            # 98 runs of 30 s
#
# Measured 1 min 48 s on this 2-core machine with 2 workers while other jobs shared the cores
# (load average 2.4 to 4.4; a QP run took ~3 s, a pinv run ~0.5 s: those that diverge stop early);
# faster on idle cores. Output: runs/sweeps/cg_offset_map/ (report.md, plots/success_map.png).
# The base shape reproduces urdf/heavy_offset.urdf exactly; the grid contains its CG (0.2, -0.05).
name: cg_offset_map
description: >
  Heavy payload (1.5 kg), CG offset varied over the payload plane (x from -0.3 to 0.3 m, y from
  -0.1 to 0.2 m, relative to the geometric centre), pinv versus qp allocation, 30 s flights to
  (1, 1, 1) with the heavy_offset scenario's gains.
base: ../heavy_offset.yaml
set:
  duration: 30.0   # as heavy_offset.yaml; some cells settle late, e.g. (0.2, 0.1) at 24 s
shape:
  name: heavy_offset
  preset: triangle
  sides: [0.54, 0.41, 0.35]   # m
  thickness: 0.01             # m
  mass: 1.5                   # kg
  cg: [0.2, -0.05, 0.0]       # m; x and y are swept below
  mounts: vertices
  drone: {type: hector}
grid:
  allocator.type: [pinv, qp]
  shape.cg[0]: {linspace: [-0.3, 0.3, 7]}
  shape.cg[1]: {linspace: [-0.1, 0.2, 7]}
