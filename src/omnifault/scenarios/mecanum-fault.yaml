name: mecanum-fault
description: >-
  The paper's mission with an obstacle on the path, driven by a mecanum base (mecanum4,
  wheels at +-0.20 m, +-0.15 m); wheel 1 locks at t = 10 s and the three others carry on.
robot: {preset: mecanum4, lx: 0.20, ly: 0.15, wheel_radius: 0.05, max_wheel_speed: 20.0,
        footprint_radius: 0.30}
dt: 0.1
duration: 70.0
start: [0.0, 0.0, 0.0]
waypoints: [[2, 0], [4, 2], [2, 4], [0, 4], [0, 2]]
waypoint_tolerance: 0.10
obstacles: [{x: 3.0, y: 1.0, radius: 0.3}]
faults: [{wheel: 1, time: 10.0, kind: locked}]
noise: {pose_std: [0.01, 0.01, 0.01], wheel_std: 0.05, seed: 0}
