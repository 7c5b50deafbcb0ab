# Four-wheel bases (omni4-x and mecanum4) on the obstacle mission of omni4x-fault: one fault of
# any kind on a random wheel, or two (each locked or free-spinning, the second at 24 s or 28 s);
# random first onset, two noise levels, a jittered start. A first wheel equal to the second is
# redrawn.
name: four-wheels
description: >-
  Four-wheel bases (omni4-x, mecanum4) on the obstacle mission: a single fault (locked, free,
  partial or stuck) or a double one (locked / free, second at 24 or 28 s) on random wheels, a
  random first onset in 5-20 s, two noise levels, jittered start; 400 runs, fault-aware.
scenario: omni4x-fault
runs: 400
seed: 4
controllers: [fault-aware]
vary:
  robot:
    choice:
      - {preset: omni4-x, wheel_radius: 0.05, body_radius: 0.20, max_wheel_speed: 20.0,
         footprint_radius: 0.25}
      - {preset: mecanum4, lx: 0.20, ly: 0.15, wheel_radius: 0.05, max_wheel_speed: 20.0,
         footprint_radius: 0.30}
  faults:
    choice:
      - [{wheel: 1, time: 10.0, kind: locked}]
      - [{wheel: 1, time: 10.0, kind: free}]
      - [{wheel: 1, time: 10.0, kind: partial, gamma: 0.5}]
      - [{wheel: 1, time: 10.0, kind: stuck, value: 3.0}]
      - [{wheel: 2, time: 10.0, kind: locked}, {wheel: 1, time: 24.0, kind: locked}]
      - [{wheel: 2, time: 10.0, kind: locked}, {wheel: 1, time: 28.0, kind: free}]
      - [{wheel: 2, time: 10.0, kind: free}, {wheel: 1, time: 24.0, kind: locked}]
      - [{wheel: 2, time: 10.0, kind: free}, {wheel: 1, time: 28.0, kind: free}]
      - [{wheel: 3, time: 10.0, kind: locked}, {wheel: 2, time: 24.0, kind: locked}]
      - [{wheel: 3, time: 10.0, kind: locked}, {wheel: 2, time: 28.0, kind: free}]
      - [{wheel: 3, time: 10.0, kind: free}, {wheel: 2, time: 24.0, kind: locked}]
      - [{wheel: 3, time: 10.0, kind: free}, {wheel: 2, time: 28.0, kind: free}]
      - [{wheel: 4, time: 10.0, kind: locked}, {wheel: 3, time: 24.0, kind: locked}]
      - [{wheel: 4, time: 10.0, kind: locked}, {wheel: 3, time: 28.0, kind: free}]
      - [{wheel: 4, time: 10.0, kind: free}, {wheel: 3, time: 24.0, kind: locked}]
      - [{wheel: 4, time: 10.0, kind: free}, {wheel: 3, time: 28.0, kind: free}]
      - [{wheel: 1, time: 10.0, kind: locked}, {wheel: 4, time: 24.0, kind: locked}]
      - [{wheel: 1, time: 10.0, kind: locked}, {wheel: 4, time: 28.0, kind: free}]
      - [{wheel: 1, time: 10.0, kind: free}, {wheel: 4, time: 24.0, kind: locked}]
      - [{wheel: 1, time: 10.0, kind: free}, {wheel: 4, time: 28.0, kind: free}]
    weights: [4, 4, 4, 4, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1]
  faults[0].wheel: {randint: [1, 4]}
  faults[0].time: {uniform: [5.0, 20.0]}
  noise.pose_std: {choice: [[0.01, 0.01, 0.01], [0.03, 0.03, 0.02]]}
  start: {jitter: [0.2, 0.2, 0.3]}
