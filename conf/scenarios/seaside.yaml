# Dragon Trail Seaside racing mix: base 1vN launches plus its hairpins and the bus-stop chicane.
name: seaside
scenarios:
  - {name: race_1v0, share: 0.15, opponents: 0}
  - {name: race_1v1, share: 0.15, opponents: 1}
  - {name: race_1v2, share: 0.15, opponents: 2}
  - {name: race_1v3, share: 0.15, opponents: 3}
  - {name: race_1v7, share: 0.10, opponents: 7}
  - {name: grid_start, share: 0.10, opponents: 7, grid: true, groups_per_world: 1, section: main_straight, launch_before_m: 0.0, time_limit_s: 30.0}
  - {name: hairpin_traffic, share: 0.10, opponents: 2, section: hairpin_2, launch_before_m: 250.0, time_limit_s: 20.0}
  - {name: bus_stop_traffic, share: 0.10, opponents: 2, section: bus_stop, launch_before_m: 250.0, time_limit_s: 20.0}
