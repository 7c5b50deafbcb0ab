name: crowd
description: >-
  Four movers (two crossing, one coming down the path, one walking a bent path) and a
  static pillar on the way to (8, 0); no fault.
robot: {wheel_radius: 0.05, body_radius: 0.20, wheel_angles_deg: [0, 120, 240],
        max_wheel_speed: 20.0, footprint_radius: 0.25}
dt: 0.1
duration: 60.0
start: [0.0, 0.0, 0.0]
waypoints: [[8.0, 0.0]]
waypoint_tolerance: 0.10
obstacles:
  - {x: 2.5, y: 0.0, radius: 0.3, vx: 0.05, vy: 0.45, at_time: 8.5}    # crossing from the right
  - {x: 4.8, y: 0.0, radius: 0.3, vx: 0.0, vy: -0.5, at_time: 15.5}    # crossing from the left
  - {x: 11.0, y: 0.5, radius: 0.3, vx: -0.35, vy: 0.0}                 # coming down the path
  - {radius: 0.3, path: [[0.0, 6.5, -3.0], [12.0, 6.5, -1.0], [20.0, 7.0, 2.5]]}   # walks, turns
  - {x: 3.8, y: 1.4, radius: 0.35}                                     # a static pillar
faults: []
noise: {pose_std: [0.01, 0.01, 0.01], wheel_std: 0.05, seed: 0, obstacle_std: 0.05}
