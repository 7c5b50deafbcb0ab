# start has three components, the jitter two half-widths
name: bad
scenario: paper
runs: 3
vary:
  start: {jitter: [0.2, 0.2]}
