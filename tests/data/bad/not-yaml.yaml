# an unclosed flow sequence
name: [bad
scenario: paper
