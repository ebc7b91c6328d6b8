# Circuit de la Sarthe racing mix (docs/paper.md §6): base launches, an 8-car grid start, a 1v1
# slipstream pass on the Mulsanne against a PID opponent on the left or the right line, and the
# final (Ford) chicanes in light traffic.
name: sarthe
scenarios:
  - {name: race_1v0, share: 0.15, opponents: 0}
  - {name: race_1v1, share: 0.15, opponents: 1}
  - {name: race_1v3, share: 0.15, opponents: 3}
  - {name: race_1v7, share: 0.15, opponents: 7}
  - {name: grid_start, share: 0.10, opponents: 7, grid: true, groups_per_world: 1, section: main_straight, launch_before_m: 0.0, time_limit_s: 40.0}
  - {name: slipstream_pass, share: 0.15, opponents: 1, section: mulsanne_1, launch_before_m: 0.0, spacing_m: [15.0, 30.0], speed_frac: [0.55, 0.7], opponent_kind: pid, pid_offsets_m: [-3.0, 3.0], pid_speed_frac: 0.8, time_limit_s: 30.0}
  - {name: final_chicane, share: 0.15, opponents: 2, section: ford_chicanes, launch_before_m: 300.0, time_limit_s: 25.0}
