# The paper's scenario (section 6) with exactly the paper's gains.
# k_p = 0.05 in x gives a 120 s time constant: reaching (1, 1, 1) takes minutes of simulated time.
name: paper_triangle
urdf: ../urdf/paper_triangle.urdf
duration: 600.0
seed: 0
initial_state:
  position: [0.0, 0.0, 0.0]
goal:
  position: [1.0, 1.0, 1.0]
rates:
  sim_hz: 1000
  control_hz: 1000
  log_hz: 20   # 600 s of flight: 12000 samples are plenty for the plots and keep memory low
rotors:
  thrust_min: 0.0
  thrust_max: 8.0
  drag_coefficient: 0.016
controller:
  type: fuzzy
  reference_velocity: integral
  gain_scaling: none   # the paper's exact numbers, whatever the payload
  thrust_law: paper
  gains:
    kp: [0.05, 0.1, 0.1]
    kd: [6.0, 6.0, 0.9]
    kp_eta: [0.1, 0.1, 0.01]
    kd_eta: [0.001, 0.001, 0.001]
    kpz: 4.0
    K: [0.1, 0.1, 0.1, 0.004, 0.008, 0.001]
    Omega: [0.1, 0.1, 0.1, 0.01, 0.01, 0.01]
    Psi: [0.01, 0.01, 0.01, 0.01, 0.01, 0.01]
allocator:
  type: pinv
