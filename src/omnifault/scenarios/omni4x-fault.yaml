name: omni4x-fault
description: >-
  The paper's mission with an obstacle on the path, driven by a four-wheel omni base in the
  X layout (omni4-x); wheel 2 locks at t = 10 s and the three others carry on.
robot: {preset: omni4-x, wheel_radius: 0.05, body_radius: 0.20, max_wheel_speed: 20.0,
        footprint_radius: 0.25}
dt: 0.1
duration: 70.0
start: [0.0, 0.0, 0.0]
waypoints: [[2, 0], [4, 2], [2, 4], [0, 4], [0, 2]]
waypoint_tolerance: 0.10
obstacles: [{x: 3.0, y: 1.0, radius: 0.3}]
faults: [{wheel: 2, time: 10.0, kind: locked}]
noise: {pose_std: [0.01, 0.01, 0.01], wheel_std: 0.05, seed: 0}
