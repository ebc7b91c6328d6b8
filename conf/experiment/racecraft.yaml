# @package _global_
# Racecraft on Maggiore (issue 43), from scratch, what `make demo` trains: the maggiore_racecraft
# mix (a quarter time trial; behind slower AI and PID cars, side by side, from the back of a
# standing grid, team races), the teacher labelling every state, traffic included, at its held
# weight, a foul priced at half what the stewards charge for it. The teacher drives at 0.97,
# 3 % under the AI's fastest clean pace at Maggiore (1.00): at 1.00 the students lapped at the
# teacher's own lap and lost it again (1 v 0 evals clean 0.17 of the time over a 12-minute run),
# at 0.97 they held it (0.68). docs/learning.md, "Racecraft from scratch".
defaults:
  - override /scenarios: maggiore_racecraft
reward:
  weights: {collision: 4.0, unsporting: 0.0, foul: 20.0}
algo:
  teacher_decay_updates: 0
trainer:
  max_minutes: 30.0
  teacher_pace: 0.97
