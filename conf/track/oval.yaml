# A short oval for tests: two 400 m straights and two R80 turns.
# Hydra: choosing this track (sophy train track=oval) also picks its car, reward table and
# scenario mix; each can still be overridden (car=..., reward=..., scenarios=...).
defaults:
  - /car@_global_.car: gt3
  - /reward@_global_.reward: maggiore
  - /scenarios@_global_.scenarios: time_trial
  - _self_
name: oval
car: gt3
reward: maggiore
scenarios: time_trial
description: short test oval, 1.3 km
geometry:
  width_m: 14.0
  wall_offset_m: 5.0
  kerb_m: 1.0
  transition_m: 40.0
  segments:
    - {straight: 200, section: main_straight, kind: straight}
    - {arc: {radius: 80, angle: 180}, section: turn_1, kind: curve}
    - {straight: 400, section: back_straight, kind: straight}
    - {arc: {radius: 80, angle: 180}, section: turn_2, kind: curve}
    - {straight: 200, section: main_straight_end, kind: straight}
