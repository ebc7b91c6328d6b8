# Any track from a centre-line CSV (x_m,y_m,w_tr_right_m,w_tr_left_m, the TUM format):
#   sophy train track=path/to/Suzuka.csv    (the dispatcher fills in geometry.csv and the name)
# It drives the GT3 with Maggiore's reward table and the generic racing mix (no named sections).
defaults:
  - /car@_global_.car: gt3
  - /reward@_global_.reward: maggiore
  - /scenarios@_global_.scenarios: generic
  - _self_
name: csv
car: gt3
reward: maggiore
scenarios: generic
description: a track from a centre-line CSV
geometry:
  csv: ???                  # the CSV path
  kerb_m: 1.0
  wall_offset_m: 4.0
