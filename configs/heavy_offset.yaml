# A heavy payload (1.5 kg) whose CG sits close to drone 2, (0.20, -0.05, 0) m from the centroid.
# The pseudo-inverse (eq. 21-22) puts most of the CG moment into equal contact *torques* on the
# three drones, which their 0.12 m arms cannot produce; the QP moves it into thrust differences
# across the payload instead (docs/allocation.md). Compare with:
#   ct-pin compare configs/heavy_offset.yaml
name: heavy_offset
urdf: ../urdf/heavy_offset.urdf
duration: 30.0
seed: 0
goal:
  position: [1.0, 1.0, 1.0]
rates:
  sim_hz: 1000
  control_hz: 1000
  log_hz: 100
rotors:
  thrust_min: 0.0
  thrust_max: 8.0
controller:
  type: fuzzy
  thrust_law: feedforward
  # The gains below are tuned for this 1.5 kg payload; another payload mass (another URDF, or
  # belief.payload_mass) rescales them (docs/controller.md, "Gain scaling").
  gain_scaling: payload
  reference_mass: 1.5   # kg
  gains:
    kp: [0.6, 0.6, 0.6]
    kd: [1.6, 1.6, 1.6]
    # K's force gains scaled with the payload's share of weight (0.1 for 0.2 kg in the paper):
    # with 1.5 kg, 0.1 leaves the velocity-error feedback 7x weaker and x overshoots by 1.3 m.
    K: [0.75, 0.75, 0.75, 0.004, 0.008, 0.001]
allocator:
  type: pinv
  force_weight: 1.0
  torque_weight: 100.0   # weighted_pinv and qp; pinv is eq. 21-22 exactly

