# The tuned preset carrying the payload along a reference trajectory (docs/trajectories.md):
# up 1 m, once around a 1 m square at that height, back to the start of the square. It stops
# (dwells) at each corner; the midpoint of the last side is passed through. Move durations are
# derived from the speed and acceleration limits (minimum jerk). The last waypoint is the goal.
# The feedforward thrust law (docs/design.md section 4.6) passes the trajectory's vertical
# acceleration to each drone's own mass; the tracking bound is in docs/trajectories.md.
base: paper_triangle_tuned.yaml
name: trajectory_square
duration: 60.0
goal:
  position: [0.0, 0.0, 1.0]
controller:
  thrust_law: feedforward
trajectory:
  kind: min_jerk
  max_speed: 0.2
  max_acceleration: 0.1
  max_yaw_rate: 0.5
  waypoints:
    - {position: [0.0, 0.0, 1.0], dwell: 2.0}
    - {position: [1.0, 0.0, 1.0], dwell: 1.0}
    - {position: [1.0, 1.0, 1.0], dwell: 1.0}
    - {position: [0.0, 1.0, 1.0], dwell: 1.0}
    - {position: [0.0, 0.5, 1.0]}
    - {position: [0.0, 0.0, 1.0]}
