# Maggiore: Extended Data Table 1 with the off-course and wall penalties 10x (0.1 each). One
# graze voids a lap, and the paper's 0.01 priced the short excursions of a fast policy at a few
# per cent of its per-step progress; with 0.1 the clean share of the evals held (docs/learning.md,
# issue 24: 0.60 / 0.72 against 0.34 / 0.04 over the last 5 evals to 20k updates, 2 seeds), at
# ~2 % of pace by 20k updates. The paper's table: reward=maggiore_paper.
name: maggiore
weights: {progress: 1.0, off_course: 0.1, off_course_linear: 0.0, wall: 0.1, tyre_slip: 0.25, passing: 0.5, collision: 4.0, rear_end: 0.1, unsporting: 0.0}
behind_m: 20.0
ahead_m: 40.0
masks: null
