# set makes the scenario invalid
name: bad
scenario: paper
runs: 3
set:
  duration: -1.0
