# sophy train: mixed-scenario QR-SAC on Ray, tracked in MLflow. `sophy train --help` lists groups.
defaults:
  - track: maggiore         # also picks car, reward and scenarios (see conf/track/*.yaml)
  - algo: qr_sac
  - replay: default
  - trainer: default
  - opponents: default
  - cluster: local
  - mlflow: local
  - env: default
  - _self_
  - optional experiment: null

seed: 0
resume: null                # a run folder or an MLflow run id
run_name: null

hydra:
  run:
    dir: ${oc.env:SOPHY_RUNS_DIR,runs}/train/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: ${oc.env:SOPHY_RUNS_DIR,runs}/multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
    name: train
  help:
    app_name: sophy train
