# Maggiore: Extended Data Table 1 with the off-course and wall penalties 10x (0.1 each). One
# graze voids a lap, and the paper's 0.01 priced the short excursions of a fast policy at 3-9 %
# of its per-step progress. With 0.1 (and the demo floor and BC) two seeds held their clean laps
# better to 20k updates (0.60 / 0.72 against 0.34 / 0.04 over the last 5 evals), a third did
# not; docs/learning.md has the figures. The paper's table: reward=maggiore_paper.
name: maggiore
weights: {progress: 1.0, off_course: 0.1, off_course_linear: 0.0, wall: 0.1, tyre_slip: 0.25, passing: 0.5, collision: 4.0, rear_end: 0.1, unsporting: 0.0}
behind_m: 20.0
ahead_m: 40.0
masks: null
