# the robot has three wheels
name: bad
scenario: paper
runs: 3
vary:
  faults[0].wheel: {choice: [1, 2, 4]}
