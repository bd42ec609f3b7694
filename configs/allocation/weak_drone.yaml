# A weak drone: the heavy_offset triangle (1.5 kg payload, CG 0.2 m towards drone 2) whose
# drone_2 has rotors that top out at 6 N (the others keep 8 N; rotors.per_drone). At level
# hover pinv asks 7.6 N of one of drone_2's rotors, beyond what it can give (weighted_pinv
# 5.7 N, within); the qp plans within each drone's own bounds, and the plant and the drone's
# mixer clip drone_2 at 6 N. Measured (6 s, qp): completed, no implied thrust outside its own
# drone's box, drone_2 clipped in 9 % of the steps. docs/allocation.md, "Drones that differ".
#   ct-pin compare configs/allocation/weak_drone.yaml
base: ../heavy_offset.yaml
name: weak_drone
rotors:
  thrust_min: 0.0
  thrust_max: 8.0
  per_drone:
    drone_2: {thrust_max: 6.0}
allocator:
  type: qp
