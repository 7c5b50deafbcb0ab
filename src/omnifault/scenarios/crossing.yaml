name: crossing
description: >-
  A person (radius 0.3 m) crosses the path at 0.5 m/s from the right and reaches it at
  t = 11.5 s, when the robot does; no fault.
robot: {wheel_radius: 0.05, body_radius: 0.20, wheel_angles_deg: [0, 120, 240],
        max_wheel_speed: 20.0, footprint_radius: 0.25}
dt: 0.1
duration: 60.0
start: [0.0, 0.0, 0.0]
waypoints: [[7.0, 0.0]]
waypoint_tolerance: 0.10
obstacles:
  # a person crossing the path at 0.5 m/s, at the crossing point (3.5, 0) at t = 11.5 s
  - {x: 3.5, y: 0.0, radius: 0.3, vx: 0.0, vy: 0.5, at_time: 11.5}
faults: []
noise: {pose_std: [0.01, 0.01, 0.01], wheel_std: 0.05, seed: 0, obstacle_std: 0.05}
