name: head-on
description: >-
  An obstacle comes down the path towards the robot at 0.4 m/s (0.1 m to its left); they
  meet after about 11.4 s; no fault.
robot: {wheel_radius: 0.05, body_radius: 0.20, wheel_angles_deg: [0, 120, 240],
        max_wheel_speed: 20.0, footprint_radius: 0.25}
dt: 0.1
duration: 60.0
start: [0.0, 0.0, 0.0]
waypoints: [[8.0, 0.0]]
waypoint_tolerance: 0.10
obstacles:
  # coming down the path at 0.4 m/s, 0.1 m to its left: the two meet at x = 3.4 m after 11.4 s
  - {x: 8.0, y: 0.1, radius: 0.3, vx: -0.4, vy: 0.0}
faults: []
noise: {pose_std: [0.01, 0.01, 0.01], wheel_std: 0.05, seed: 0, obstacle_std: 0.05}
