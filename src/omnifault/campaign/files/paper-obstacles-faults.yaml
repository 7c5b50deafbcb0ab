# The obstacle mission (Fig. 6) with random faults and obstacles moved around their positions.
name: paper-obstacles-faults
description: >-
  The paper's obstacle mission (Fig. 6): a random locked wheel at a random onset, jittered start
  and obstacles (a draw that puts the start or a waypoint inside an obstacle is redrawn).
scenario: paper-obstacles
runs: 300
seed: 2
controllers: [fault-aware, unaware, oracle]
vary:
  faults[0].wheel: {choice: [1, 2, 3]}
  faults[0].time: {uniform: [5.0, 40.0]}
  start: {jitter: [0.2, 0.2, 0.3]}
  obstacles[*]: {jitter: [0.2, 0.2, 0.0]}
