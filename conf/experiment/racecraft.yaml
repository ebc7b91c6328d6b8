# @package _global_
# Racecraft on Maggiore: the team mix with an unsporting-contact penalty, from a time-trial warm
# start (give it: trainer.init_from=<time-trial checkpoint>); no demonstration table.
defaults:
  - override /scenarios: maggiore_team
reward:
  # The paper's collision weight; a foul (the unsporting rule, which the stewards penalise) costs
  # 4x on top. 16 against 8, from the same warm start: 2.0 and 2.7 at-fault collisions a race
  # over 2 seeds against 14.7 (docs/learning.md, "With stewards").
  weights: {collision: 4.0, unsporting: 16.0}
trainer:
  max_minutes: 30.0
  demo_share: 0.0
