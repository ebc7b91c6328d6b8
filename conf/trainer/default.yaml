# Epochs, run limits, evaluation and checkpoints.
epoch_updates: 500          # gradient steps per epoch (paper: 6,000); weights go out after each
max_epochs: 1000
max_minutes: 30.0           # 0 = no time limit
car_steps_per_update: 64    # fresh data: one update per 64 collected car-steps (on 2 cores, plain SAC learned better at 1 per 64 than at 1 per 16)
chunk_steps: 25             # env steps a worker collects between weight refreshes / hand-offs
eval_every_epochs: 2
eval_worlds: 1              # worlds (of cluster.cars_per_world cars) one eval spans
eval_laps: 1                # an eval task lasts long enough for this many timed laps
eval_time_limit_s: null     # or a fixed length (s)
checkpoint_every_epochs: 1
warmup_speed_mph: [0.0, 60.0]
mistake_slots: 8            # launch points kept from eval losses of control
mistake_share: 0.1          # share of training tasks launched from them
mistake_lookback_s: 2.0
max_task_s: null            # caps every training task (s); null: each scenario's own limit
stuck_reset_s: 5.0          # a 1v0 training car off course or stopped this long restarts elsewhere
log_every_updates: 100
# Demonstration table (RLPD-style symmetric sampling; 0 = off, the paper's pure-RL path):
demo_share: 0.0             # the demo table's share of every batch at the first update (0: none; the teacher labels every row instead) ...
demo_decay_updates: 20000   # ... decaying linearly to demo_floor over this many updates
demo_floor: 0.2             # the demo table's share from then on (<= demo_share; demo tasks stop at the decay's end)
demo_task_share: 0.34       # share of tasks driven by the built-in AI while it lasts
demo_pace: [0.9, 1.0]       # their pace, as fractions of the reference speed profile
init_from: null            # warm start: a checkpoint's networks (file, folder or models:/ URI); fresh counters
teacher_pace: null          # the teacher's pace when algo.teacher_weight > 0 (null: the AI's fastest clean pace, found and cached)
teacher_clear_m: 0.0         # > 0: the teacher labels only cars with no other car this close along the track (m); RL alone races in traffic
