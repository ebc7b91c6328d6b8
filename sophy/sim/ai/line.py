"""The line the built-in AI and the PID drivers follow: the track's and the racing line's fields
per point, sampled at an arc length, and the AI's per-car skill."""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

from sophy.sim.kernel import JIT, clamp, interp_at
from sophy.sim.reference import ReferenceLap

BIAS_FADE_RADIUS_M = 500.0  # a car's line bias is gone where the racing line bends tighter than this radius



#: The track's and the racing line's per-point fields the drivers read, by name (the ``ref_*``
#: fields are the racing line's, zeros for a driver without one), and the lap's length and spacing.
Line = namedtuple("Line", "x y heading curvature width_left width_right ref_offset ref_heading ref_curvature "
                          "ref_speed length_m ds_m")


def line_of(track, ref: ReferenceLap | None, speed: np.ndarray | None = None) -> Line:
    """The line's fields; ``ref_speed`` is ``[profiles, points]``: ``speed`` (one profile or
    several, one per car's :attr:`Skill.profile`), by default the reference lap's own."""
    zeros = np.zeros(track.n_points)
    fields = {"offset": zeros, "heading": zeros, "curvature": zeros, "speed": zeros} if ref is None else {
        "offset": ref.offset, "heading": ref.heading, "curvature": ref.curvature,
        "speed": ref.speed if speed is None else speed}
    fields["speed"] = np.atleast_2d(fields["speed"])
    return Line(x=track.x, y=track.y, heading=track.heading, curvature=track.curvature, width_left=track.width_left,
                width_right=track.width_right, **{f"ref_{k}": np.ascontiguousarray(v, np.float64) for k, v in fields.items()},
                length_m=float(track.length_m), ds_m=float(track.ds_m))


#: The AI's per-car skill and state (flat, the driver's own arrays; ``pass_side`` is +1 passing
#: on the left, -1 right, 0 not passing), its edge margin and its car's size (m).
#: ``profile`` is each car's row of the line's ``ref_speed``.
Skill = namedtuple("Skill", "pace line_bias pass_side margin length width ghost profile")


# ---------------------------------------------------------------------- the line, sampled
@njit(inline="always", **JIT)
def at(line, field, s):
    return interp_at(field, s, line.length_m, line.ds_m)


@njit(inline="always", **JIT)
def angle_at(line, field, s):
    return interp_at(field, s, line.length_m, line.ds_m, True)


@njit(inline="always", **JIT)
def preview(speed):
    """Pure-pursuit preview distance: short in hairpins, long at speed."""
    return clamp(0.45 * speed + 3.0, 6.0, 60.0)


@njit(inline="always", **JIT)
def bias_at(line, bias, s):
    """A car's own line: its lateral bias off the racing line on the straights, none where the
    line bends (a line moved sideways through a corner at the limit's speed leaves the track)."""
    return bias * clamp(1.0 - abs(at(line, line.ref_curvature, s)) * BIAS_FADE_RADIUS_M, 0.0, 1.0)
