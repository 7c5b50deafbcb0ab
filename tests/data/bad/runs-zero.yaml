# runs must be at least 1
name: bad
scenario: paper
runs: 0
