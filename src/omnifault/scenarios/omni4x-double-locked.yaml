name: omni4x-double-locked
description: >-
  A four-wheel omni base (omni4-x) with wheel 1 locking at t = 8 s and the adjacent wheel 2 at
  t = 16 s: the two rolling constraints leave one direction of motion (Lie rank 1), so the robot
  must detect the second fault and stop safely.
robot: {preset: omni4-x, wheel_radius: 0.05, body_radius: 0.20, max_wheel_speed: 20.0,
        footprint_radius: 0.25}
dt: 0.1
duration: 60.0
start: [0.0, 0.0, 0.0]
waypoints: [[2, 0], [4, 2], [2, 4], [0, 4], [0, 2]]
waypoint_tolerance: 0.10
obstacles: [{x: 3.0, y: 1.0, radius: 0.3}]
faults: [{wheel: 1, time: 8.0, kind: locked}, {wheel: 2, time: 16.0, kind: locked}]
noise: {pose_std: [0.01, 0.01, 0.01], wheel_std: 0.05, seed: 0}
