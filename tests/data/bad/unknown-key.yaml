# an unknown top-level key
name: bad
scenario: paper
runs: 3
colour: red
