# the paper scenario has one fault: faults[2] does not exist
name: bad
scenario: paper
runs: 3
vary:
  faults[2].time: {uniform: [5.0, 30.0]}
