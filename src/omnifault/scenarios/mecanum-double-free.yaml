name: mecanum-double-free
description: >-
  A mecanum base (mecanum4) loses the drive of wheel 1 at t = 8 s and of wheel 4 at t = 16 s
  (both spin freely): the two remaining wheels and the free wheels' rollers still span the
  three degrees of freedom (Lie rank 3), so the mission can be completed.
robot: {preset: mecanum4, lx: 0.20, ly: 0.15, wheel_radius: 0.05, max_wheel_speed: 20.0,
        footprint_radius: 0.30}
dt: 0.1
duration: 90.0
start: [0.0, 0.0, 0.0]
waypoints: [[2, 0], [4, 2], [2, 4], [0, 4], [0, 2]]
waypoint_tolerance: 0.10
obstacles: [{x: 3.0, y: 1.0, radius: 0.3}]
faults: [{wheel: 1, time: 8.0, kind: free}, {wheel: 4, time: 16.0, kind: free}]
noise: {pose_std: [0.01, 0.01, 0.01], wheel_std: 0.05, seed: 0}
