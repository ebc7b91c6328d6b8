# Extended Data Table 1, Maggiore, as the paper gives it (`reward=maggiore_paper`).
name: maggiore_paper
weights: {progress: 1.0, off_course: 0.01, off_course_linear: 0.0, wall: 0.01, tyre_slip: 0.25, passing: 0.5, collision: 4.0, rear_end: 0.1, unsporting: 0.0}
behind_m: 20.0
ahead_m: 40.0
masks: null
