# A person crossing the robot's way at a random speed, heading and time, and a wheel locking
# at a random time around the encounter.
name: moving-obstacles
description: >-
  The crossing of `crossing-fault` with the mover drawn at 0-0.6 m/s in any direction
  (crossing, head-on, overtaken, overtaking), passing near the path around when the robot
  gets there, and a random locked wheel at 6-14 s (before, during or after the encounter).
scenario: crossing-fault
runs: 300
seed: 11
controllers: [fault-aware]
vary:
  # the velocity uniform on the square of half-width 0.6 / sqrt(2): speeds 0-0.6 m/s, every
  # heading
  obstacles[0].vx: {uniform: [-0.4243, 0.4243]}
  obstacles[0].vy: {uniform: [-0.4243, 0.4243]}
  # where and when it passes: near the path, around the robot's arrival there (11.5 s)
  obstacles[0].x: {uniform: [2.5, 4.5]}
  obstacles[0].y: {uniform: [-0.3, 0.3]}
  obstacles[0].at_time: {uniform: [9.0, 14.0]}
  faults[0].wheel: {choice: [1, 2, 3]}
  faults[0].time: {uniform: [6.0, 14.0]}
  start: {jitter: [0.1, 0.1, 0.3]}
