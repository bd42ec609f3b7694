base: ../heavy_offset.yaml
name: weak_drone
rotors:
  thrust_min: 0.0
  thrust_max: 8.0
  per_drone:
    drone_2: {thrust_max: 6.0}
allocator:
  type: qp
