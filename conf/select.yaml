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
  max_per_run: 4            # the newest epoch checkpoints of each run
  filter:
    opponents: 3            # built-in AI cars in the common eval race
    laps: 1
    seeds: [0, 1]
    minimize: [best_lap_s, off_course_s, collisions]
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
