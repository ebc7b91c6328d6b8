# Circuit de la Sarthe (approximation): ~13.6 km. In order: the Dunlop chicane after the start line,
# the Esses, Tertre Rouge, the Mulsanne straight cut by two chicanes, Mulsanne corner,
# Indianapolis, Arnage, the Porsche curves, and the Ford chicanes close to the line.
# Hydra: choosing this track (sophy train track=sarthe) also picks its car, reward table and
# scenario mix; each can still be overridden (car=..., reward=..., scenarios=...).
defaults:
  - /car@_global_.car: x2019
  - /reward@_global_.reward: sarthe
  - /scenarios@_global_.scenarios: sarthe
  - _self_
name: sarthe
car: x2019
reward: sarthe
scenarios: sarthe
ai_pace: 0.82  # the built-in AI fraction of its learned limit (about 1.24x, as the field laps 0.8 of the reference profile)
double_points: true  # the exhibition counted Sarthe double in team scoring
description: Le Mans, 13.6 km, Mulsanne straight with two chicanes, standing grid start
stated_length_m: 13626
# Reward masks (section names) read by the reward layer: the off-course penalty is doubled and
# the passing bonus masked in the first and final chicanes.
masks:
  off_course_double: [dunlop_chicane, ford_chicanes]
  passing_off: [dunlop_chicane, ford_chicanes]
geometry:
  width_m: 13.0
  wall_offset_m: 6.0
  kerb_m: 1.0
  grass_grip: 0.6
  transition_m: 30.0
  elevation: [[0.0, 60.0], [0.05, 52.0], [0.12, 66.0], [0.5, 50.0], [0.7, 42.0], [0.9, 58.0]]
  segments:
    - {straight: 269, section: main_straight, kind: straight}
    - {arc: {radius: 250, angle: -50}, section: dunlop_curve, kind: curve}
    - {arc: {radius: 20, angle: 45}, section: dunlop_chicane, kind: chicane}
    - {arc: {radius: 20, angle: -45}}
    - {straight: 175, section: dunlop_bridge, kind: straight}
    - {arc: {radius: 70, angle: 60}, section: esses, kind: curve}
    - {arc: {radius: 70, angle: -60}}
    - {straight: 143, section: tertre_approach, kind: straight}
    - {arc: {radius: 110, angle: -70}, section: tertre_rouge, kind: curve}
    - {straight: 1560, section: mulsanne_1, kind: straight}
    - {arc: {radius: 20, angle: -45}, section: mulsanne_chicane_1, kind: chicane}
    - {arc: {radius: 20, angle: 90}}
    - {arc: {radius: 20, angle: -45}}
    - {straight: 1359, section: mulsanne_2, kind: straight}
    - {arc: {radius: 20, angle: 45}, section: mulsanne_chicane_2, kind: chicane}
    - {arc: {radius: 20, angle: -90}}
    - {arc: {radius: 20, angle: 45}}
    - {straight: 1288, section: mulsanne_3, kind: straight}
    - {arc: {radius: 900, angle: -8}, section: mulsanne_kink, kind: curve}
    - {straight: 320, section: mulsanne_approach, kind: straight}
    - {arc: {radius: 35, angle: -105}, section: mulsanne_corner, kind: curve}
    - {straight: 2600, section: indianapolis_approach, kind: straight}
    - {arc: {radius: 250, angle: 20}, section: indianapolis, kind: curve}
    - {arc: {radius: 40, angle: -62}}
    - {straight: 1230, section: arnage_approach, kind: straight}
    - {arc: {radius: 30, angle: -80}, section: arnage, kind: curve}
    - {straight: 1094, section: porsche_approach, kind: straight}
    - {arc: {radius: 110, angle: -30}, section: porsche_curves, kind: curve}
    - {arc: {radius: 90, angle: 90}}
    - {arc: {radius: 130, angle: -25}}
    - {straight: 1624, section: maison_blanche, kind: straight}
    - {arc: {radius: 150, angle: -40}, section: ford_curve, kind: curve}
    - {straight: 142, section: ford_approach, kind: straight}
    - {arc: {radius: 25, angle: 50}, section: ford_chicanes, kind: chicane}
    - {arc: {radius: 25, angle: -50}}
    - {straight: 80}
    - {arc: {radius: 25, angle: -45}}
    - {arc: {radius: 25, angle: 45}}
    - {straight: 229, section: main_straight_end, kind: straight}
