# Lago Maggiore GP (approximation): ~5.8 km GP circuit with a long main straight, two hairpins,
# a chicane and fast sweepers. Real GT3 laps of such a circuit run about 105-125 s.
# Hydra: choosing this track (sophy train track=maggiore) also picks its car, reward table and
# scenario mix; each can still be overridden (car=..., reward=..., scenarios=...).
defaults:
  - /car@_global_.car: gt3
  - /reward@_global_.reward: maggiore
  - /scenarios@_global_.scenarios: maggiore
  - _self_
name: maggiore
car: gt3
reward: maggiore
scenarios: maggiore
description: GP circuit, long main straight, two hairpins, a chicane, fast sweepers
stated_length_m: 5800
geometry:
  width_m: 13.0
  wall_offset_m: 6.0
  kerb_m: 1.0
  grass_grip: 0.6
  transition_m: 30.0
  elevation: [[0.0, 200.0], [0.2, 206.0], [0.45, 214.0], [0.7, 204.0], [0.85, 198.0]]
  segments:
    - {straight: 558, section: main_straight, kind: straight}
    - {arc: {radius: 60, angle: -90}, section: turn_1, kind: curve}
    - {straight: 248, section: t1_exit, kind: straight}
    - {arc: {radius: 110, angle: 35}, section: esses, kind: curve}
    - {arc: {radius: 110, angle: -35}}
    - {straight: 346, section: approach_4, kind: straight}
    - {arc: {radius: 22, angle: -180}, section: hairpin_4, kind: curve}
    - {straight: 272, section: hairpin_4_exit, kind: straight}
    - {arc: {radius: 140, angle: 90}, section: turn_5, kind: curve}
    - {straight: 950, section: back_straight, kind: straight}
    - {arc: {radius: 35, angle: 50}, section: chicane_6_7, kind: chicane}
    - {arc: {radius: 35, angle: -50}}
    - {straight: 346, section: approach_8, kind: straight}
    - {arc: {radius: 45, angle: -90}, section: turn_8, kind: curve}
    - {straight: 272, section: short_8_9, kind: straight}
    - {arc: {radius: 80, angle: 60}, section: turn_9, kind: curve}
    - {arc: {radius: 60, angle: -90}, section: turn_10, kind: curve}
    - {straight: 724, section: approach_11, kind: straight}
    - {arc: {radius: 18, angle: -160}, section: hairpin_11, kind: curve}
    - {straight: 308, section: t11_exit, kind: straight}
    - {arc: {radius: 220, angle: 40}, section: turn_12, kind: curve}
    - {straight: 235, section: approach_13, kind: straight}
    - {arc: {radius: 70, angle: 60}, section: final_corner, kind: curve}
    - {straight: 437, section: main_straight_start, kind: straight}
