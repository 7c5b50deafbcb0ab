name: healthy
description: The paper's mission without a fault (mode 0).
robot: {wheel_radius: 0.05, body_radius: 0.20, wheel_angles_deg: [0, 120, 240],
        max_wheel_speed: 20.0, footprint_radius: 0.25}
dt: 0.1
duration: 60.0
start: [0.0, 0.0, 0.0]
waypoints: [[2, 0], [4, 2], [2, 4], [0, 4], [0, 2]]
waypoint_tolerance: 0.10
obstacles: []
faults: []
noise: {pose_std: [0.01, 0.01, 0.01], wheel_std: 0.05, seed: 0}
