# Monza: a real circuit, its centre line and widths from the TUM racetrack-database
# (https://github.com/TUMFTM/racetrack-database, LGPL-3.0; centre lines from OpenStreetMap,
# widths from satellite images). The file ships unmodified in
# circuits/ under its own licence (circuits/NOTICE, docs/tracks.md). It drives the GT3 with Maggiore's
# reward table on a racing mix from its own sections, like any CSV track (conf/track/csv.yaml).
defaults:
  - /car@_global_.car: gt3
  - /reward@_global_.reward: maggiore
  - /scenarios@_global_.scenarios: generic
  - _self_
name: monza
car: gt3
reward: maggiore
scenarios: generic
description: "Autodromo Nazionale Monza, 5.8 km: long straights, three chicanes, the Parabolica; real GT3 qualifying laps about 1:47"
geometry:
  circuit: Monza
