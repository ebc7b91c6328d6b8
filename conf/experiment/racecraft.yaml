# @package _global_
# Racecraft on Maggiore (issue 33): the passing mix from a time-trial warm start (give it:
# trainer.init_from=<time-trial checkpoint>). A foul costs what the stewards charge for it
# (reward.weights.foul, metres of progress per penalty second, about the race speed), once, not
# a flag on every step of contact; the teacher labels every state, traffic included (the
# built-in AI's manners), through the Q filter of the warm critics, so RL may pass where the
# AI would not. docs/learning.md, "Racecraft that passes".
defaults:
  - override /scenarios: maggiore_passing
reward:
  weights: {collision: 4.0, unsporting: 0.0, foul: 40.0}
algo:
  teacher_weight: 2.0
  teacher_q_filter: true
  teacher_only_updates: 0
  teacher_decay_updates: 0
trainer:
  max_minutes: 30.0
  demo_share: 0.0
