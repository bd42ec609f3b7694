# The rectangle_4 plate with every drone canted 20 deg inward (urdf/shapes/rectangle_canted_20.yaml;
# docs/shapes.md, "Canted mounts"), flown with the gains of configs/rectangle_4.yaml, goal (1, 1, 1).
name: rectangle_canted_20
urdf: ../urdf/rectangle_canted_20.urdf
duration: 30.0
seed: 0
initial_state:
  position: [0.0, 0.0, 0.0]
goal:
  position: [1.0, 1.0, 1.0]
rates:
  sim_hz: 1000
  control_hz: 1000
  log_hz: 50
rotors:
  thrust_min: 0.0
  thrust_max: 8.0
  drag_coefficient: 0.016
controller:
  type: fuzzy
  reference_velocity: integral
  # The gains below hold for this URDF's 0.5 kg payload; another payload mass (another URDF,
  # or belief.payload_mass) rescales them (docs/controller.md, "Gain scaling").
  gain_scaling: payload
  reference_mass: 0.5   # kg
  # feedforward: a canted drone's thrust also pushes sideways, so the paper law's ~5x gain on
  # each drone's vertical share (docs/allocation.md section 6) becomes an unplanned lateral
  # force; measured at 30 s: paper 14 cm off, feedforward 0.24 mm (docs/shapes.md)
  thrust_law: feedforward
  gains:
    kp: [0.6, 0.6, 0.6]
    kd: [1.6, 1.6, 1.6]
    kp_eta: [0.1, 0.1, 0.01]
    kd_eta: [0.001, 0.001, 0.001]
    kpz: 4.0
    K: [0.1, 0.1, 0.1, 0.004, 0.008, 0.001]
    Omega: [0.1, 0.1, 0.1, 0.01, 0.01, 0.01]
    Psi: [0.01, 0.01, 0.01, 0.01, 0.01, 0.01]
allocator:
  type: pinv
