# @package _global_
# Racecraft on Maggiore, from scratch, what `make demo` trains: the maggiore_racecraft mix (a
# quarter time trial; behind slower AI and PID cars, side by side, from the back of a standing
# grid, team races), with the teacher as a proposal in every scenario, traffic included (issue
# 52): at each step the critics choose, car by car, between the actor's action and the teacher's
# (the built-in AI at 0.97, 3 % under its fastest clean pace), and the actor keeps the teacher's
# labels in its loss at the held weight. A foul is priced at half what the stewards charge.
# Against the teacher in the loss alone (issue 43's recipe), 2 seeds of 12 minutes: 4 v 4 after
# penalties 2.67 and 1.44:1 against 0.62-0.96:1, and 2.5-3.5 at-fault collisions a race against
# 3.25-8.6. docs/learning.md, "Racecraft through the hybrid".
defaults:
  - override /scenarios: maggiore_racecraft
reward:
  weights: {collision: 4.0, unsporting: 0.0, foul: 20.0}
algo:
  teacher_decay_updates: 0
  teacher_role: proposal
  proposal_imitation: true
trainer:
  max_minutes: 30.0
  teacher_pace: 0.97
