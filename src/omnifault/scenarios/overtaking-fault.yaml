name: overtaking-fault
description: >-
  The overtaking of `overtaking`; wheel 3 locks at t = 6 s, as the robot closes in.
robot: {wheel_radius: 0.05, body_radius: 0.20, wheel_angles_deg: [0, 120, 240],
        max_wheel_speed: 20.0, footprint_radius: 0.25}
dt: 0.1
duration: 60.0
start: [0.0, 0.0, 0.0]
waypoints: [[9.0, 0.0]]
waypoint_tolerance: 0.10
obstacles:
  # walking ahead along the path at 0.1 m/s: the robot (0.3 m/s) catches up after about 7.5 s
  - {x: 1.5, y: 0.05, radius: 0.3, vx: 0.1, vy: 0.0}
faults: [{wheel: 3, time: 6.0, kind: locked}]
noise: {pose_std: [0.01, 0.01, 0.01], wheel_std: 0.05, seed: 0, obstacle_std: 0.05}
