# @package _global_
# Time trial on the chosen track (default Maggiore): 1v0 only, 30 minutes.
defaults:
  - override /scenarios: time_trial
trainer:
  max_minutes: 30.0
algo:
  # The teacher's weight held at 5 x |Q| (no decay): over 2 seeds the students hold their clean
  # laps far better than with the decay to 1 x |Q| (docs/learning.md, issue 42).
  teacher_decay_updates: 0
