# @package _global_
# A tiny end-to-end run: the oval, tiny networks, two short epochs, one rollout worker.
defaults:
  - override /track: oval
algo:
  hidden: [32, 32]
  threads: 1                # a 32x32 network gains nothing from a second thread
  batch_size: 64
replay:
  capacity_total: 20000
  min_fill: 400
env:
  features: {n_course_points: 20, max_nearby: 2}
trainer:
  epoch_updates: 150
  max_epochs: 6
  max_minutes: 3.0
  chunk_steps: 10
  car_steps_per_update: 8
  eval_every_epochs: 1
  eval_time_limit_s: 10.0    # an eval of a student that drives (the teacher) finishes within the run
  max_task_s: 15.0
  log_every_updates: 20
  demo_share: 0.0           # the pure-RL path (tests/test_demo.py runs the smoke with demonstrations)
  teacher_pace: 0.9         # the teacher at a set pace: no pace search in every test's fresh runs folder
cluster:
  rollout_workers: 1
  worlds_per_worker: 1
  cars_per_world: 8
