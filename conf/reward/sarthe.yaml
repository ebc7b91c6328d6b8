# Extended Data Table 1, Sarthe: linear off-course penalty (doubled in the first and final
# chicanes, see masks in conf/track/sarthe.yaml), unsporting collisions, no tyre-slip term.
name: sarthe
weights: {progress: 1.0, off_course: 0.0, off_course_linear: 5.0, wall: 0.01, tyre_slip: 0.0, passing: 0.5, collision: 5.0, rear_end: 0.1, unsporting: 5.0}
behind_m: 20.0
ahead_m: 40.0
masks: null
