# Lago Maggiore passing mix (the paper's skill scenarios, issue 33): launches behind slower
# built-in AI cars at a spread of pace gaps, side by side into corners, copies of the policy as
# team-mates, grid starts, and 1 v 7 from the back; a share of time trial keeps the pace.
name: maggiore_passing
scenarios:
  - {name: race_1v0, share: 0.10, opponents: 0}
  - {name: behind_slow_1v1, share: 0.15, opponents: 1, opponent_kind: ai, formation: behind, ai_pace: [0.79, 0.91], time_limit_s: 40.0}
  - {name: behind_slow_1v3, share: 0.15, opponents: 3, opponent_kind: ai, formation: behind, ai_pace: [0.84, 0.91], time_limit_s: 60.0}
  - {name: abreast_1v1, share: 0.10, opponents: 1, opponent_kind: ai, formation: abreast, speed_frac: [0.6, 0.85], time_limit_s: 20.0}
  - {name: abreast_hairpin, share: 0.05, opponents: 1, opponent_kind: ai, formation: abreast, section: hairpin_4, launch_before_m: 150.0, speed_frac: [0.7, 0.9], time_limit_s: 15.0}
  - {name: back_of_1v7, share: 0.10, opponents: 7, opponent_kind: ai, formation: behind, time_limit_s: 90.0}
  - {name: team_4v4, share: 0.15, agents: 4, opponents: 4, time_limit_s: 60.0}
  - {name: team_grid, share: 0.15, agents: 4, opponents: 4, grid: true, groups_per_world: 1, section: main_straight, launch_before_m: 0.0, time_limit_s: 40.0}
  - {name: hairpin_traffic, share: 0.05, opponents: 2, section: hairpin_4, launch_before_m: 250.0, time_limit_s: 20.0}
