# the weights of a choice must have a finite sum
name: bad
scenario: paper
runs: 3
vary:
  faults[0].wheel: {choice: [1, 2], weights: [1.0e308, 1.0e308]}
