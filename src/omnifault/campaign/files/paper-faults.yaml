# The paper's mission with a random locked wheel at a random time, noise level and start pose.
name: paper-faults
description: >-
  The paper's mission (Fig. 4) with one locked wheel chosen at random, a random onset between
  5 s and 30 s, two noise levels and a jittered start; each run with the three controllers.
scenario: paper
runs: 500
seed: 1
controllers: [fault-aware, unaware, oracle]
vary:
  faults[0].wheel: {choice: [1, 2, 3]}
  faults[0].time: {uniform: [5.0, 30.0]}
  noise.pose_std: {choice: [[0.01, 0.01, 0.01], [0.03, 0.03, 0.02]]}
  start: {jitter: [0.2, 0.2, 0.3]}
