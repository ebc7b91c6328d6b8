# sophy select: Pareto filter, n-athlon, committee lists, round robin, MLflow champion.
# Takes the same track= and experiment= choices as sophy train.
defaults:
  - track: maggiore
  - env: default
  - mlflow: local
  - _self_
  - optional experiment: null

select:
  sources: null             # null: every run of the track's MLflow experiment; or run ids / checkpoint folders
  experiment: null          # null: the track's experiment
  max_per_run: 4            # the newest epoch checkpoints of each run (and its checkpoints/best/ beside them)
  filter:
    opponents: 3            # built-in AI cars in the common eval race
    laps: 1
    seeds: [0, 1]
    minimize: [best_lap_s, off_course_s, at_fault_collisions, penalties]
  nathlon:                  # skill tests; section null = chosen from the track
    - {name: time_trial, kind: time_trial}
    - {name: grid_start, kind: grid_start}
    - {name: slipstream_pass, kind: slipstream_pass}
    - {name: chicane_traffic, kind: chicane_traffic}
    - {name: defend, kind: defend}
  nathlon_seeds: [0, 1]
  include: []               # the committee: always keep these candidates...
  exclude: []               # ...and never these
  top_k: 3
  round_robin: false        # --round-robin
  races_per_pair: 2
  team_size: 4              # 4 v 4
  laps: 1
  double_points: null       # null: the track decides (Sarthe counts double)
  starter: {checkpoint: null, switch_m: 2100.0}
  start: {rolling: 0.0, retire_after_s: 20.0}   # rolling 0: a standing start from the staggered grid
  stewards:                 # penalties served as added race time (sophy.race.stewards)
    enabled: true
    collision_penalty_s: 2.0  # an at-fault collision...
    heavy_penalty_s: 5.0      # ...closing at heavy_mps or more
    heavy_mps: 4.0
    warn_below_mps: 1.0       # closing slower than this: a warning
    cut_penalty_s: 1.0        # an excursion that gained time: max(cut_penalty_s, cut_gain_factor * gain)
    cut_gain_factor: 2.0
    cut_tolerance_s: 0.1      # a gain up to this is none (a warning for track limits)
    victim_window_s: 2.0      # an excursion this soon after a contact the car did not cause is excused
  parallel: false           # races on Ray workers
  register: true            # a registered model version per candidate, alias champion on the winner
  model_name: null          # null: sophy-<track>
  seed: 0

hydra:
  run:
    dir: ${oc.env:SOPHY_RUNS_DIR,runs}/select/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
    name: select
  help:
    app_name: sophy select
