# 1v0 time trial: every car of a world is an agent car alone on its part of the lap.
name: time_trial
scenarios:
  - {name: time_trial, share: 1.0, opponents: 0, speed_frac: [0.3, 0.9], lateral_m: 1.5}
