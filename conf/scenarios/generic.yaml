# A racing mix for any track, made from its own sections: the base 1vN launches over the whole
# lap, a grid start on its longest straight, and traffic on its slowest curve and its tightest
# chicane. The "@..." picks are resolved on the track when a run starts (a track without a chicane
# drops that scenario); name a real section instead to choose one yourself.
name: generic
scenarios:
  - {name: race_1v0, share: 0.15, opponents: 0}
  - {name: race_1v1, share: 0.15, opponents: 1}
  - {name: race_1v2, share: 0.15, opponents: 2}
  - {name: race_1v3, share: 0.15, opponents: 3}
  - {name: race_1v7, share: 0.10, opponents: 7}
  - {name: grid_start, share: 0.10, opponents: 7, grid: true, groups_per_world: 1, section: "@longest_straight", launch_before_m: 0.0, time_limit_s: 30.0}
  - {name: hairpin_traffic, share: 0.10, opponents: 2, section: "@slowest_curve", launch_before_m: 250.0, time_limit_s: 20.0}
  - {name: chicane_traffic, share: 0.10, opponents: 2, section: "@tightest_chicane", launch_before_m: 300.0, time_limit_s: 20.0}
