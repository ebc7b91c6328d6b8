# Dragon Trail Seaside (approximation): ~5.2 km, a rough triangle with three slow hairpins at its
# corners, a downhill S in sector 2, a bus-stop chicane in the final sector, ~38 m of elevation.
# Hydra: choosing this track (sophy train track=seaside) also picks its car, reward table and
# scenario mix; each can still be overridden (car=..., reward=..., scenarios=...).
defaults:
  - /car@_global_.car: road
  - /reward@_global_.reward: seaside
  - /scenarios@_global_.scenarios: seaside
  - _self_
name: seaside
car: road
reward: seaside
scenarios: seaside
description: coastal circuit, rough triangle, three hairpins, bus-stop chicane, 38 m elevation change
stated_length_m: 5209
geometry:
  width_m: 12.0
  wall_offset_m: 5.0
  kerb_m: 1.0
  grass_grip: 0.6
  transition_m: 30.0
  elevation: [[0.0, 12.0], [0.12, 18.0], [0.25, 44.0], [0.36, 20.0], [0.5, 10.0], [0.66, 6.0], [0.8, 16.0], [0.92, 14.0]]
  segments:
    - {straight: 401, section: main_straight, kind: straight}
    - {arc: {radius: 16, angle: 150}, section: hairpin_1, kind: curve}
    - {arc: {radius: 120, angle: -30}, section: t2_kink, kind: curve}
    - {straight: 431, section: back_1, kind: straight}
    - {arc: {radius: 85, angle: 45}, section: downhill_s, kind: curve}
    - {arc: {radius: 85, angle: -45}}
    - {straight: 560, section: sector2_straight, kind: straight}
    - {arc: {radius: 220, angle: 25}, section: t5_sweeper, kind: curve}
    - {straight: 495, section: approach_2, kind: straight}
    - {arc: {radius: 15, angle: 140}, section: hairpin_2, kind: curve}
    - {arc: {radius: 140, angle: -45}, section: t7, kind: curve}
    - {straight: 653, section: back_2, kind: straight}
    - {arc: {radius: 55, angle: 60}, section: t8_t9, kind: curve}
    - {arc: {radius: 55, angle: -60}}
    - {straight: 642, section: approach_3, kind: straight}
    - {arc: {radius: 18, angle: 150}, section: hairpin_3, kind: curve}
    - {arc: {radius: 100, angle: -35}, section: t11, kind: curve}
    - {straight: 466, section: sector3_straight, kind: straight}
    - {arc: {radius: 70, angle: 50}, section: t12_t13, kind: curve}
    - {arc: {radius: 70, angle: -45}}
    - {straight: 352, section: final_approach, kind: straight}
    - {arc: {radius: 22, angle: -45}, section: bus_stop, kind: chicane}
    - {arc: {radius: 22, angle: 90}}
    - {arc: {radius: 22, angle: -45}}
    - {straight: 320, section: main_straight_start, kind: straight}
