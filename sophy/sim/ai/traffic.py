"""The built-in AI's racecraft: follow a slower car, pass it on a straight, hold a lane beside one."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sophy.sim.ai.line import at
from sophy.sim.kernel import JIT, along_gap, wrap

ALONGSIDE_M = 1.0  # a car whose centre is within a car length plus this is alongside
LANE_GAP_M = 1.25  # the clearance the AI keeps to a car alongside
YIELD_MPS = 2.0  # a car whose line is blocked by a car alongside and ahead drops this far below its speed
FOLLOW_GAP_M = 2.0  # the bumper gap the AI keeps to a car ahead at rest (a grid slot's is 3.4 m)...
FOLLOW_TIME_S = 0.25  # ... plus this many seconds of its speed
FOLLOW_GAIN = 0.6  # m/s of target speed per m of gap off that
SLIPSTREAM_TIME_S = 0.08  # ... or this many, closing up in the slipstream of a slower car before a straight
PULL_OUT_M = (1.0, 10.0)  # a pass starts from the slipstream, this close behind (bumper gap, m)...
PASS_LANE_GAP_M = 1.5  # ... into a lane this much clear of the car passed (m, side to side)...
PASS_FROM_MPS = 15.0  # ... and only from this speed (a grid does not start by passing)
AHEAD_M = 40.0  # a car further ahead than this (bumper to bumper) does not hold the AI up


@njit(inline="always", **JIT)
def _bumper_gap(s_i, s_j, length_m, car_length):
    """How far car j is ahead of car i along the lap, bumper to bumper (negative: behind)."""
    gap = wrap(s_j - s_i, length_m)
    if gap > length_m / 2:
        gap -= length_m
    return gap - car_length


@njit(inline="always", **JIT)
def _nearest_ahead(gi, base, n_cars, st, line, sk, lateral, behind_m):
    """The nearest car in the way of a car ``gi`` that drives at ``lateral`` (within a car width
    plus 0.6 m of it), from ``behind_m`` behind (bumper to bumper) to AHEAD_M ahead: its flat
    index (-1 if none) and bumper gap (the first on ties)."""
    best, jn = np.inf, -1
    for j in range(n_cars):
        gj = base + j
        gap = _bumper_gap(st.s[gi], st.s[gj], line.length_m, sk.length)
        if (gj != gi and st.active[gj] and gap > -behind_m and gap < AHEAD_M
                and abs(st.lateral[gj] - lateral) < sk.width + 0.6 and gap < best):
            best, jn = gap, gj
    return jn, best


@njit(inline="always", **JIT)
def pass_or_follow(gi, base, n_cars, st, line, sk, target_n, target_v, free_ahead):
    """Brake for a slower car ahead, or pull out to pass it when there is room: car ``gi``'s
    target offset and speed, and the deceleration (m/s^2) it needs to match the speed of the
    car ahead before closing on it to FOLLOW_GAP_M (0 if none).

    A pass is a commitment: once out of the car's wake the passer keeps its side for as long as
    the car it passes is in the way of its own line, from AHEAD_M ahead to alongside, so it does
    not fall back in behind the moment it stops being blocked. It starts only where the next
    seconds are straight and free of braking (``free_ahead``), from the slipstream, into a free
    lane; where they end it goes on only if the passer's nose is past the other's middle (the
    corner is then its own), and is given up otherwise: the passer tucks in behind."""
    n_i = st.lateral[gi]
    v_i = math.hypot(st.vx[gi], st.vy[gi])
    tn, tv = target_n, target_v
    jn, best = _nearest_ahead(gi, base, n_cars, st, line, sk, n_i, 1.0)
    # Held up by a slower car before a straight: close up in its slipstream, pull out from there.
    held_up = jn >= 0 and math.hypot(st.vx[jn], st.vy[jn]) < target_v - 1.0 and free_ahead
    passing, jp = False, -1
    if sk.pass_side[gi] != 0:  # a pass under way: the car in the way of our own line
        jp, gap_p = _nearest_ahead(gi, base, n_cars, st, line, sk, target_n, sk.length + ALONGSIDE_M)
        passing = jp >= 0 and (free_ahead or gap_p < -0.5 * sk.length)
    elif held_up and PULL_OUT_M[0] < best < PULL_OUT_M[1] and v_i > PASS_FROM_MPS:
        jp, passing = jn, True
    lane = sk.width + PASS_LANE_GAP_M
    wl = at(line, line.width_left, st.s[gi]) - sk.width / 2 - 1.0
    wr = at(line, line.width_right, st.s[gi]) - sk.width / 2 - 1.0
    if passing and sk.pass_side[gi] == 0:
        # The side is chosen once per pass (the one with more room), so the line does not
        # flick, and only into a lane free from alongside to the car passed and beyond.
        nj = st.lateral[jp]
        side = 1 if (wl - nj) > (nj + wr) else -1
        lane_n = min(nj + lane, wl) if side > 0 else max(nj - lane, -wr)
        jl, gap_l = _nearest_ahead(gi, base, n_cars, st, line, sk, lane_n, sk.length + ALONGSIDE_M)
        passing = jl < 0 or gap_l > best + PULL_OUT_M[1]
        if passing:
            sk.pass_side[gi] = side
    if passing:
        nj = st.lateral[jp]
        tn = min(nj + lane, wl) if sk.pass_side[gi] > 0 else max(nj - lane, -wr)
        # Follow whatever is in the passing lane; the car passed only while the two still overlap
        # across (a car half out of its wake is by it, not behind it).
        jf, gap_f = _nearest_ahead(gi, base, n_cars, st, line, sk, tn, 1.0)
        if jn >= 0 and (jn != jp or abs(st.lateral[jp] - n_i) < sk.width + 0.2) and best < gap_f:
            jf, gap_f = jn, best
    else:
        sk.pass_side[gi] = 0
        jf, gap_f = jn, best
    decel_need = 0.0
    if jf >= 0:
        vj = math.hypot(st.vx[jf], st.vy[jf])
        if v_i > vj:
            decel_need = (v_i * v_i - vj * vj) / (2.0 * max(gap_f - FOLLOW_GAP_M, 0.5))
        # Hold a gap of FOLLOW_GAP_M plus FOLLOW_TIME_S at speed (SLIPSTREAM_TIME_S held up
        # before a straight): under a grid slot's standing gap, so a standing grid moves off
        # together instead of one car at a time.
        gap_time = SLIPSTREAM_TIME_S if held_up else FOLLOW_TIME_S
        tv = min(tv, vj + FOLLOW_GAIN * (gap_f - (FOLLOW_GAP_M + gap_time * v_i)))
    return tn, tv, decel_need


@njit(inline="always", **JIT)
def hold_lane(gi, base, n_cars, st, line, sk, tn, tv, straight_ahead):
    """Never steer into a car alongside: with a car overlapping (centres within a car length
    plus ALONGSIDE_M), keep the target at least a car width plus LANE_GAP_M off its side (the
    lane's bounds are returned with the target and the speed). On a straight the two run side
    by side (a standing grid moves off so, two by two); into a bend a car whose line is blocked
    so by a car ahead of it lifts, to tuck in behind; a car squeezed closer than the lane allows
    by a car level or ahead lifts anywhere."""
    s_i, n_i = st.s[gi], st.lateral[gi]
    keep = sk.width + LANE_GAP_M
    upper, lower = np.inf, -np.inf
    squeezed_by = np.inf  # the speed of the slowest car alongside, level or ahead, too close across
    for j in range(n_cars):
        gj = base + j
        side = st.lateral[gj] - n_i
        gap = along_gap(st.s[gj], s_i, line.length_m)
        if gj != gi and st.active[gj] and _alongside(gap, side, sk):
            if side > 0:
                upper = min(upper, st.lateral[gj] - keep)
            else:
                lower = max(lower, st.lateral[gj] + keep)
            if abs(side) < sk.width + 0.5 * LANE_GAP_M and gap > -0.5:
                squeezed_by = min(squeezed_by, math.hypot(st.vx[gj], st.vy[gj]))
    # Closer across than the lane allows (in a fast bend neither can move over in time): the car
    # not ahead lifts, so the two come apart along the track instead.
    if squeezed_by < np.inf:
        tv = min(tv, squeezed_by - YIELD_MPS)
    if lower > upper:  # boxed in on both sides: hold the present line
        held = n_i
    else:
        held = min(max(tn, lower), upper)
    if not abs(held - tn) > 0.5 or straight_ahead:
        return held, tv, lower, upper
    # Blocked by a car ahead (its centre in front): give the corner up.
    slower = np.inf
    for j in range(n_cars):
        gj = base + j
        side = st.lateral[gj] - n_i
        gap = along_gap(st.s[gj], s_i, line.length_m)
        if (gj != gi and st.active[gj] and _alongside(gap, side, sk) and gap > 0
                and (side > 0) == (tn > held)):
            slower = min(slower, math.hypot(st.vx[gj], st.vy[gj]))
    if slower < np.inf:
        tv = min(tv, slower - YIELD_MPS)
    return held, tv, lower, upper


@njit(inline="always", **JIT)
def _alongside(centre_gap, side, sk):
    """Whether a car ``centre_gap`` m along and ``side`` m across is alongside: beside within a
    car length plus ALONGSIDE_M, or so close across that the bodies would touch within a car
    length plus 0.2 m along (a squeeze, which must open again, not a car to follow)."""
    beside = abs(side) > sk.width + 0.2 and abs(side) < 2 * sk.width + 2 * LANE_GAP_M
    squeezed = abs(side) <= sk.width + 0.2 and abs(centre_gap) < sk.length + 0.2
    return (abs(centre_gap) < sk.length + ALONGSIDE_M and beside) or squeezed
