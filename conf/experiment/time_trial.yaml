# @package _global_
# Time trial on the chosen track (default Maggiore): 1v0 only, 30 minutes.
defaults:
  - override /scenarios: time_trial
trainer:
  max_minutes: 30.0
