# gaussian is not a distribution (normal is)
name: bad
scenario: paper
runs: 3
vary:
  faults[0].time: {gaussian: [10.0, 2.0]}
