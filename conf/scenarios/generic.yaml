# A racing mix for any track: 1vN launches over the whole lap and a grid start, no named sections.
name: generic
scenarios:
  - {name: race_1v0, share: 0.2, opponents: 0}
  - {name: race_1v1, share: 0.2, opponents: 1}
  - {name: race_1v2, share: 0.15, opponents: 2}
  - {name: race_1v3, share: 0.15, opponents: 3}
  - {name: race_1v7, share: 0.15, opponents: 7}
  - {name: grid_start, share: 0.15, opponents: 7, grid: true, groups_per_world: 1, time_limit_s: 30.0}
