# a Latin-1 byte on line 3
name: bad
scenario: café
runs: 3
