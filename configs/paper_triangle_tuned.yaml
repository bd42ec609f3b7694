# The paper's system (section 6) with a faster, documented gain set (docs/controller.md):
# k_p = 0.6, k_d = 1.6 on every axis (poles at -0.6 and -1.0 1/s) instead of the paper's
# k_p/k_d = 0.05/6 in x (a 120 s time constant). Settles in about 13 s.
name: paper_triangle_tuned
urdf: ../urdf/paper_triangle.urdf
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
  # The gains below hold for this URDF's 0.2 kg payload; another payload mass (another URDF,
  # or belief.payload_mass) rescales them (docs/controller.md, "Gain scaling").
  gain_scaling: payload
  reference_mass: 0.2   # kg
  thrust_law: paper
  # Each drone low-pass filters its own F/T reading (not in the paper): with 0.1 N / 0.01 N m
  # sensor noise it keeps the contact-wrench error under 0.01 N / 0.001 N m (docs/controller.md).
  ft_filter_time_constant: 0.05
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
