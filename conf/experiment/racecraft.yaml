# @package _global_
# Racecraft on Maggiore: the team mix with an unsporting-contact penalty, from a time-trial warm
# start (give it: trainer.init_from=<time-trial checkpoint>); no demonstration table.
defaults:
  - override /scenarios: maggiore_team
reward:
  weights: {collision: 4.0, unsporting: 8.0}   # the paper's collision weight; fouls cost double on top
trainer:
  max_minutes: 30.0
  demo_share: 0.0
