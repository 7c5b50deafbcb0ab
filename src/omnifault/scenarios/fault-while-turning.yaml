name: fault-while-turning
description: >-
  Wheel 2 locks at t = 6 s, while the robot is turning the corner at the second waypoint.
robot: {wheel_radius: 0.05, body_radius: 0.20, wheel_angles_deg: [0, 120, 240],
        max_wheel_speed: 20.0, footprint_radius: 0.25}
dt: 0.1
duration: 60.0
start: [0.0, 0.0, 0.0]
waypoints: [[2, 0, 0.0], [2, 2, 1.5708], [0, 2, 3.1416], [0, 0, 4.7124]]
waypoint_tolerance: 0.10
obstacles: []
faults: [{wheel: 2, time: 6.0, kind: locked}]
noise: {pose_std: [0.01, 0.01, 0.01], wheel_std: 0.05, seed: 0}
