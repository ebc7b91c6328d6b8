# Spa: a real circuit, its centre line and widths from the TUM racetrack-database
# (https://github.com/TUMFTM/racetrack-database, LGPL-3.0; centre lines from OpenStreetMap,
# widths from satellite images). The file ships unmodified in
# circuits/ under its own licence (circuits/NOTICE, docs/tracks.md). It drives the GT3 with Maggiore's
# reward table on a racing mix from its own sections, like any CSV track (conf/track/csv.yaml).
defaults:
  - /car@_global_.car: gt3
  - /reward@_global_.reward: maggiore
  - /scenarios@_global_.scenarios: generic
  - _self_
name: spa
car: gt3
reward: maggiore
scenarios: generic
description: "Spa-Francorchamps, 7.0 km: Eau Rouge and Raidillon, the Kemmel straight, Pouhon; real GT3 laps about 2:17"
geometry:
  circuit: Spa
