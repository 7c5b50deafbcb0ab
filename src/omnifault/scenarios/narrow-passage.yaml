name: narrow-passage
description: >-
  A gap 0.8 m wide between two obstacles (0.3 m wider than the footprint); wheel 1 locks at
  t = 4 s, before the robot reaches the gap.
robot: {wheel_radius: 0.05, body_radius: 0.20, wheel_angles_deg: [0, 120, 240],
        max_wheel_speed: 20.0, footprint_radius: 0.25}
dt: 0.1
duration: 80.0
start: [0.0, 0.0, 0.0]
waypoints: [[1.5, 0.0], [4.5, 0.0], [5.5, 1.5]]
waypoint_tolerance: 0.10
obstacles:
  - {x: 3.0, y: 0.9, radius: 0.5}
  - {x: 3.0, y: -0.9, radius: 0.5}
faults: [{wheel: 1, time: 4.0, kind: locked}]
noise: {pose_std: [0.01, 0.01, 0.01], wheel_std: 0.05, seed: 0}
