# Lago Maggiore racecraft mix: the racing mix plus team groups, where the learning policy races
# copies of itself as a team does (bench/race_vs_ai.py counts collisions between team-mates).
name: maggiore_team
scenarios:
  - {name: race_1v0, share: 0.10, opponents: 0}
  - {name: race_1v1, share: 0.10, opponents: 1}
  - {name: race_1v3, share: 0.10, opponents: 3}
  - {name: race_1v7, share: 0.10, opponents: 7}
  - {name: team_2v2, share: 0.10, agents: 2, opponents: 2}
  - {name: team_4v4, share: 0.20, agents: 4, opponents: 4, time_limit_s: 60.0}
  - {name: team_grid, share: 0.15, agents: 4, opponents: 4, grid: true, groups_per_world: 1, section: main_straight, launch_before_m: 0.0, time_limit_s: 40.0}
  - {name: hairpin_traffic, share: 0.075, opponents: 2, section: hairpin_4, launch_before_m: 250.0, time_limit_s: 20.0}
  - {name: chicane_traffic, share: 0.075, opponents: 2, section: chicane_6_7, launch_before_m: 300.0, time_limit_s: 20.0}
