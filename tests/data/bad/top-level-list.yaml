# a campaign file is a mapping, not a list
- name: bad
- scenario: paper
