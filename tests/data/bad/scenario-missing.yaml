# the scenario file does not exist beside this file
name: bad
scenario: nowhere.yaml
runs: 3
