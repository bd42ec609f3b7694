# The box_below_4 payload (urdf/shapes/box_below_4.yaml; every geometry and mass number lives in its URDF)
# flown with the tuned gain preset of configs/paper_triangle_tuned.yaml, goal (1, 1, 1).
name: box_below_4
urdf: ../urdf/box_below_4.urdf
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
  # The gains below hold for this URDF's 0.8 kg payload; another payload mass (another URDF,
  # or belief.payload_mass) rescales them (docs/controller.md, "Gain scaling").
  gain_scaling: payload
  reference_mass: 0.8   # kg
  # feedforward, not paper: this payload's CG moment is carried by force differences between
  # drones, which eq. 26 as written amplifies by k_pz (m_i + m_o/n) = 4.8x; with the qp
  # allocator the paper law then drifts away (docs/shapes.md). Both allocators fly with this.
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
