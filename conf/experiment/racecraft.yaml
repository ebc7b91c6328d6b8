# @package _global_
# Racecraft on Maggiore: the team mix with heavier contact penalties, from a time-trial warm
# start (give it: trainer.init_from=<time-trial checkpoint>); no demonstration table.
defaults:
  - override /scenarios: maggiore_team
reward:
  weights: {collision: 12.0, unsporting: 8.0}
trainer:
  max_minutes: 30.0
  demo_share: 0.0
