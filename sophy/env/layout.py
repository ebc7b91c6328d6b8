"""The observation's layout, defined once: the order of its blocks and the clip of standardised
values; and the reward kernel's columns. ``sophy/env/features.py`` declares each block's size, range and meaning and lays the
blocks out in this order; the feature kernel (``sophy/env/kernels.py``) writes block ``i`` at
``starts[i]`` of a row, naming the blocks by the ``F_*`` indices below."""

CLIP = 5.0  # standardised features are clipped to [-CLIP, CLIP]

#: The blocks in observation order; ``starts[i]`` is where block i begins in a row.
FEATURE_ORDER = (
    "velocity", "angular_velocity", "acceleration", "tyre_load", "slip_angle", "progress", "inclination",
    "heading_to_centre_line", "course_left", "course_centre", "course_right", "wall_contact", "off_course",
    "steering", "throttle", "brake", "car_contact", "slipstream", "nearby_position", "nearby_velocity",
    "nearby_acceleration", "nearby_present",
)
(F_VEL, F_ANG, F_ACC, F_LOAD, F_SLIP, F_PROG, F_INCL, F_HEAD, F_LEFT, F_CENTRE, F_RIGHT, F_WALL, F_OFF, F_STEER,
 F_THROTTLE, F_BRAKE, F_CONTACT, F_SLIPSTREAM, F_NPOS, F_NVEL, F_NACC, F_NPRES) = range(len(FEATURE_ORDER))

#: The reward kernel's columns (``sophy/env/kernels.py:rewards``), in order: the components it
#: computes (``sophy/env/rewards.py`` adds the race statistics' ``foul``).
REWARD_COLUMNS = ("progress", "off_course", "off_course_linear", "wall", "tyre_slip", "passing", "collision",
                  "rear_end", "unsporting")
(R_PROGRESS, R_OFF_COURSE, R_OFF_COURSE_LINEAR, R_WALL, R_TYRE_SLIP, R_PASSING, R_COLLISION, R_REAR_END,
 R_UNSPORTING) = range(len(REWARD_COLUMNS))
