"""The built-in AI's speed law: the pedal that follows its speed profile."""

from __future__ import annotations

import math

from numba import njit

from sophy.sim.kernel import JIT, clamp, resistance

ACCEL_GAIN = 5.0  # the AI's speed law: m/s^2 of acceleration asked per m/s below (or above) its target
FEEDBACK_DECEL = 6.0  # m/s^2: the most the speed law's feedback brakes, but...
CLOSING_MARGIN = 1.3  # ... this many times what a car closing on the one ahead needs to match its speed
SPEED_LEAD_S = 0.1  # the AI reads its speed target this far ahead: its pedal holds for a 0.1 s step


@njit(inline="always", **JIT)
def speed_law(k, st, ck, target_speed, accel_ff, max_decel):
    """The AI's pedal: the acceleration its speed profile asks for (``accel_ff``, m/s^2, fed
    forward) plus ``ACCEL_GAIN`` per m/s of speed error, turned into a pedal by the car's own
    forces: drive ``min(F_max, P / v)``, brake ``F_brake``, less drag and rolling resistance. Far
    below its target it is full throttle; in a braking zone it brakes at the profile's rate, so it
    reaches each corner at the corner's speed."""
    speed = math.hypot(st.vx[k], st.vy[k])
    # The feedback brakes no harder than ``max_decel``: braking for the profile is its feed
    # forward, and a full stamp on the brakes to hold a gap spins a car in a bend; only a car
    # closing on the one ahead brakes as hard as it must.
    feedback = max(ACCEL_GAIN * (target_speed - speed), -max_decel)
    force = ck.m * (accel_ff + feedback) + resistance(ck, speed, 1.0)
    if force >= 0.0:
        return min(force / min(ck.max_drive_force, ck.power / max(speed, 1.0)), 1.0)
    return max(force / ck.max_brake_force, -1.0)

