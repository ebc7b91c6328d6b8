# @package _global_
# The track's racing mix (1v0-1v7 plus skill scenarios) against the opponent population.
trainer:
  max_minutes: 30.0
