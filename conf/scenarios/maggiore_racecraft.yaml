# Lago Maggiore racecraft mix (issue 43), trained from scratch: a quarter of time trial keeps the
# pace; the rest puts the agent behind slower cars where a pass pays, as the paper's skill
# scenarios do: behind slower built-in AI cars (1 v 1, 1 v 3, the back of 1 v 7), in the
# slipstream of a PID car holding a set line on the two long straights, side by side, a crowded
# standing grid (from its back), and team races against the AI with copies of the policy as
# team-mates, on the lap and from a standing grid.
name: maggiore_racecraft
scenarios:
  - {name: race_1v0, share: 0.25, opponents: 0, speed_frac: [0.3, 0.9], lateral_m: 1.5}
  - {name: behind_slow_1v1, share: 0.10, opponents: 1, opponent_kind: ai, formation: behind, ai_pace: [0.79, 0.91], time_limit_s: 40.0}
  - {name: behind_slow_1v3, share: 0.10, opponents: 3, opponent_kind: ai, formation: behind, ai_pace: [0.84, 0.91], time_limit_s: 60.0}
  - {name: back_of_1v7, share: 0.08, opponents: 7, opponent_kind: ai, formation: behind, time_limit_s: 90.0}
  - {name: slipstream_back, share: 0.05, opponents: 1, opponent_kind: pid, formation: behind, pid_offsets_m: [-2.0, 0.0, 2.0], pid_speed_frac: 0.85, section: back_straight, launch_before_m: 60.0, spacing_m: [6.0, 15.0], speed_frac: [0.8, 0.9], time_limit_s: 25.0}
  - {name: slipstream_main, share: 0.03, opponents: 1, opponent_kind: pid, formation: behind, pid_offsets_m: [-2.0, 0.0, 2.0], pid_speed_frac: 0.85, section: main_straight, launch_before_m: 60.0, spacing_m: [6.0, 15.0], speed_frac: [0.8, 0.9], time_limit_s: 20.0}
  - {name: abreast_1v1, share: 0.05, opponents: 1, opponent_kind: ai, formation: abreast, speed_frac: [0.6, 0.85], time_limit_s: 20.0}
  - {name: crowded_grid, share: 0.08, agents: 1, opponents: 7, opponent_kind: ai, formation: behind, grid: true, groups_per_world: 1, section: main_straight, launch_before_m: 0.0, time_limit_s: 40.0}
  - {name: team_grid, share: 0.14, agents: 4, opponents: 4, opponent_kind: ai, grid: true, groups_per_world: 1, section: main_straight, launch_before_m: 0.0, time_limit_s: 40.0}
  - {name: team_4v4, share: 0.12, agents: 4, opponents: 4, opponent_kind: ai, time_limit_s: 60.0}
