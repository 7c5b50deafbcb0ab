name: fault-before-obstacle
description: >-
  Wheel 3 locks at t = 3 s, about a metre before an obstacle that sits on the straight line to
  the goal.
robot: {wheel_radius: 0.05, body_radius: 0.20, wheel_angles_deg: [0, 120, 240],
        max_wheel_speed: 20.0, footprint_radius: 0.25}
dt: 0.1
duration: 60.0
start: [0.0, 0.0, 0.0]
waypoints: [[5, 0]]
waypoint_tolerance: 0.10
obstacles: [{x: 2.6, y: 0.05, radius: 0.4}]
faults: [{wheel: 3, time: 3.0, kind: locked}]
noise: {pose_std: [0.01, 0.01, 0.01], wheel_std: 0.05, seed: 0}
