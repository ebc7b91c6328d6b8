# Any track from a centre-line CSV (x_m,y_m,w_tr_right_m,w_tr_left_m, the TUM format):
#   sophy train track=path/to/Suzuka.csv    (the dispatcher fills in geometry.csv and the name)
# A sidecar Suzuka.yaml next to the CSV may name sections and set widths, walls, kerbs and an
# elevation profile (sophy.sim.track_io.SIDECAR_KEYS); a key set here (not null) overrides it.
# It drives the GT3 with Maggiore's reward table, on a racing mix made from the track's own
# sections (conf/scenarios/generic.yaml); every key can be overridden as usual.
defaults:
  - /car@_global_.car: gt3
  - /reward@_global_.reward: maggiore
  - /scenarios@_global_.scenarios: generic
  - _self_
name: csv
car: gt3
reward: maggiore
scenarios: generic
geometry:
  csv: ???                  # the CSV path
  description: null         # null: the sidecar's, or "centre line from X.csv"
  kerb_m: null              # null: the sidecar's, or 1.0
  wall_offset_m: null       # null: the sidecar's, or 4.0
  width_m: null             # null: the CSV's widths (or the sidecar's)
  width_left_m: null
  width_right_m: null
  elevation: null           # [[lap_fraction, z_m], ...]; null: the sidecar's, or flat
  ai_pace: null             # null: the sidecar's, or 0.88
