# Observation features, input delays and the episode limit of the race env.
features: {n_course_points: 60, lookahead_s: 6.0, min_span_m: 60.0, max_nearby: 8, forward_m: 80.0, rear_m: 40.0, max_speed_mps: 100.0}
delay: {perception_ms: 0.0, action_ms: 0.0, jitter_prob: 0.0, jitter_max_ms: 100.0}
filter_delayed: true        # drop transitions hit by a network delay (docs/paper.md §1)
