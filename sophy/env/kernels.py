"""Compiled observation features and pair rewards (numba, cached on disk): the env's one
implementation of both (they read the world's arrays in place, by name).

:func:`features` writes the whole observation of each agent car in one pass, the features
``sophy/env/features.py`` declares (names, ranges, standardisation). :func:`rewards` computes the
nine reward components ``sophy/env/rewards.py`` defines. ``tests/test_env_kernels.py`` holds both
against slow numpy references (``tests/reference_env.py``). Like the simulator's kernels they
never allocate (``_nrt=False``); ``NUMBA_DISABLE_JIT=1`` runs them as plain Python.

Two differences from the references, both at rounding level: the course points here are
computed in float64 from the car's exact position and heading, where the reference multiplies
float32 matrices (its world-to-car offsets lose ~1e-4 m to float32 rounding); and sums over the
other cars run in index order, where numpy sums pairwise.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

from sophy.env.layout import (CLIP, F_ACC, F_ANG, F_BRAKE, F_CONTACT, F_HEAD, F_INCL, F_LEFT, F_LOAD, F_NPOS,
                              F_NPRES, F_OFF, F_PROG, F_SLIP, F_SLIPSTREAM, F_STEER, F_THROTTLE, F_VEL, F_WALL,
                              R_COLLISION, R_OFF_COURSE, R_OFF_COURSE_LINEAR, R_PASSING, R_PROGRESS, R_REAR_END,
                              R_TYRE_SLIP, R_UNSPORTING, R_WALL)
from sophy.env.race_stats import closes_in, fouls
from sophy.sim.kernel import along_gap

JIT = dict(cache=True, error_model="numpy", nogil=True, _nrt=False)

#: The feature computer's track fields, per point (slope, bank and their derivatives along the
#: track, elevation), and its course lines sampled finely (``lines[m, 3 lines, (x, y, z)]``,
#: float32) at the course points' fractions of the span (``frac``).
FeatureTrack = namedtuple("FeatureTrack", "slope bank dbank dslope z lines frac")
#: The lap's length, 1 / the fine lines' spacing, the course span's look-ahead (s) and least
#: length (m), the nearby cars' window (m behind, m ahead), the world's cars and nearby slots.
FeatureParams = namedtuple("FeatureParams", "length inv_fine_ds lookahead_s min_span_m rear_m forward_m n_cars max_nearby")
#: The reward computer's per-section flags (straight, off-course doubled, passing off), the
#: passing window (m behind, m ahead), the lap's length and the world's cars.
RewardParams = namedtuple("RewardParams", "straight off_course_double passing_off behind_m ahead_m length n_cars")
@njit(**JIT)
def _standardise(row, mean, inv_std):
    """``clip((x - mean) * inv_std, -CLIP, CLIP)`` over a row, in float32 (a vector loop)."""
    lo, hi = np.float32(-CLIP), np.float32(CLIP)
    for f in range(row.shape[0]):
        x = (row[f] - mean[f]) * inv_std[f]
        row[f] = min(max(x, lo), hi)


@njit(**JIT)
def _scalars(row, o, k, st, ft, fp):
    """The car's own blocks (velocity to heading, the flags and pedals) into ``row``."""
    vx, vy = st.vx[k], st.vy[k]
    idx = st.track_index[k]
    rel = st.yaw[k] - st.track_heading[k]
    c_rel, s_rel = math.cos(rel), math.sin(rel)
    slope, bank = ft.slope[idx], ft.bank[idx]
    v_along = vx * c_rel - vy * s_rel
    blocks = (
        (F_VEL, vx), (F_VEL, vy), (F_VEL, v_along * slope),
        (F_ANG, v_along * ft.dbank[idx]), (F_ANG, v_along * ft.dslope[idx]), (F_ANG, st.yaw_rate[k]),
        (F_ACC, st.ax[k]), (F_ACC, st.ay[k]), (F_ACC, v_along**2 * ft.dslope[idx]),
    )
    for b in range(len(blocks)):  # three (x, y, z) blocks
        row[o[blocks[b][0]] + b % 3] = blocks[b][1]
    for t in range(st.tyre_load.shape[1]):
        row[o[F_LOAD] + t] = st.tyre_load[k, t]
        row[o[F_SLIP] + t] = st.slip_angle[k, t]
    phase = 2 * np.pi * st.s[k] / fp.length
    row[o[F_PROG]] = math.sin(phase)
    row[o[F_PROG] + 1] = math.cos(phase)
    row[o[F_INCL]] = slope * c_rel + bank * s_rel
    row[o[F_INCL] + 1] = bank * c_rel - slope * s_rel
    row[o[F_HEAD]] = s_rel
    row[o[F_HEAD] + 1] = c_rel
    row[o[F_WALL]] = st.wall_contact[k]
    row[o[F_OFF]] = st.off_course[k]
    row[o[F_STEER]] = st.steer[k]
    row[o[F_THROTTLE]] = st.throttle[k]
    row[o[F_BRAKE]] = st.brake[k]
    row[o[F_SLIPSTREAM]] = st.slipstream[k]


@njit(**JIT)
def _course(row, o, k, st, ft, fp):
    """The course points of the three lines ahead of car ``k``, egocentric (x, y, z)."""
    lines, frac, inv_fine_ds = ft.lines, ft.frac, fp.inv_fine_ds
    n_fine = lines.shape[0]
    x, y, yaw = st.x[k], st.y[k], st.yaw[k]
    z = ft.z[st.track_index[k]]
    c, s = math.cos(yaw), math.sin(yaw)
    span = max(fp.lookahead_s * math.hypot(st.vx[k], st.vy[k]), fp.min_span_m)
    s0 = st.s[k]  # in [0, length) already
    kp = frac.shape[0]
    for i in range(kp):
        p = int(np.rint((s0 + span * frac[i]) * inv_fine_ds))
        while p >= n_fine:
            p -= n_fine
        for line in range(3):
            dx, dy = lines[p, line, 0] - x, lines[p, line, 1] - y
            at = o[F_LEFT + line] + 3 * i
            row[at] = dx * c + dy * s
            row[at + 1] = -dx * s + dy * c
            row[at + 2] = lines[p, line, 2] - z


@njit(**JIT)
def _nearby(row, o, k, st, contact, fp, order, key):
    """Up to ``max_nearby`` cars from ``rear_m`` behind to ``forward_m`` ahead, nearest first
    (a stable sort on the distance, as ``np.argsort(kind="stable")``), egocentric."""
    n_cars, max_nearby = fp.n_cars, fp.max_nearby
    w, slot = k // n_cars, k % n_cars
    base = w * n_cars
    dist, active = st.distance_m, st.active
    any_contact = False
    for j in range(n_cars):
        any_contact |= contact[w, slot, j]
        gap = along_gap(dist[base + j], dist[k], fp.length)
        inside = gap >= -fp.rear_m and gap <= fp.forward_m and active[base + j] and j != slot
        key[j] = abs(gap) if inside else np.inf
        q = j  # insertion: after every equal key, so the order is stable
        while q > 0 and key[order[q - 1]] > key[j]:
            order[q] = order[q - 1]
            q -= 1
        order[q] = j
    row[o[F_CONTACT]] = any_contact
    for f in range(o[F_NPOS], o[F_NPRES] + max_nearby):  # absent slots hold zeros
        row[f] = 0.0
    kk = min(max_nearby, n_cars - 1)
    ci, si = math.cos(st.yaw[k]), math.sin(st.yaw[k])
    vx_k, vy_k = st.vx[k] * ci - st.vy[k] * si, st.vx[k] * si + st.vy[k] * ci
    ax_k, ay_k = st.ax[k] * ci - st.ay[k] * si, st.ax[k] * si + st.ay[k] * ci
    for q in range(kk):
        j = order[q]
        if key[j] == np.inf:
            continue
        g = base + j
        cj, sj = math.cos(st.yaw[g]), math.sin(st.yaw[g])
        pairs = ((st.x[g] - st.x[k], st.y[g] - st.y[k]),
                 (st.vx[g] * cj - st.vy[g] * sj - vx_k, st.vx[g] * sj + st.vy[g] * cj - vy_k),
                 (st.ax[g] * cj - st.ay[g] * sj - ax_k, st.ax[g] * sj + st.ay[g] * cj - ay_k))
        for b in range(3):
            dx, dy = pairs[b]
            row[o[F_NPOS + b] + 2 * q] = dx * ci + dy * si
            row[o[F_NPOS + b] + 2 * q + 1] = -dx * si + dy * ci
        row[o[F_NPRES] + q] = 1.0


@njit(**JIT)
def features(out, cars, st, contact, ft, fp, starts, mean, inv_std, standardise, order, key):
    """The observation rows of ``cars`` into ``out`` (float32 ``[len(cars), size]``), from the
    world's per-car arrays ``st`` (:data:`~sophy.sim.kernel.CarArrays`) and its ``contact``
    flags; ``ft`` and ``fp`` are the computer's :class:`FeatureTrack` and :class:`FeatureParams`;
    ``starts[i]`` is where block i begins in a row; ``order`` and ``key`` (``[n_cars]``) are
    scratch. With ``standardise`` each value becomes ``clip((x - mean) * inv_std, -CLIP, CLIP)``
    in float32, as ``FeatureComputer.__call__``.
    """
    for r in range(cars.shape[0]):
        k = cars[r]
        row = out[r]
        _scalars(row, starts, k, st, ft, fp)
        _course(row, starts, k, st, ft, fp)
        # also the contact flag, and with one car or no slots only that and the zeros
        _nearby(row, starts, k, st, contact, fp, order, key)
        if standardise:
            _standardise(row, mean, inv_std)


@njit(**JIT)
def _lateral_speed(st, g):
    rel = st.yaw[g] - st.track_heading[g]
    return st.vx[g] * math.sin(rel) + st.vy[g] * math.cos(rel)


@njit(**JIT)
def _own_rewards(out, r, k, st, before, rp):
    """The car's own components (progress, the two off-course forms, wall, tyre slip) into row
    ``r`` of ``out``; ``before`` is the step's :class:`~sophy.env.rewards.RaceSnapshot`."""
    kph = 3.6 * math.hypot(st.vx[k], st.vy[k])
    d_off = st.off_course_time[k] - before.off_course_time[k]
    d_wall = st.wall_time[k] - before.wall_time[k]
    out[r, R_PROGRESS] = 0.0 if st.off_course[k] else st.distance_m[k] - before.distance_m[k]
    out[r, R_OFF_COURSE] = -d_off * kph**2
    out[r, R_OFF_COURSE_LINEAR] = -d_off * kph * (2.0 if rp.off_course_double[st.section[k]] else 1.0)
    out[r, R_WALL] = -d_wall * kph**2
    slip = 0.0
    for t in range(st.slip_ratio.shape[1]):
        slip += min(abs(st.slip_ratio[k, t]), 1.0) * abs(st.slip_angle[k, t])
    out[r, R_TYRE_SLIP] = -slip


@njit(**JIT)
def rewards(out, cars, st, before, contact, kind, rp):
    """The kernel's components of ``cars`` into ``out`` (columns ``R_*``, in
    ``rewards.KERNEL_COMPONENTS`` order, signed as the components), as ``rewards.py`` defines
    them, from the world's per-car arrays ``st`` (:data:`~sophy.sim.kernel.CarArrays`), the
    step's ``before`` snapshot, its contact flags and parts, and the computer's
    :class:`RewardParams`."""
    n_cars, length = rp.n_cars, rp.length
    dist_before, dist = before.distance_m, st.distance_m
    for r in range(cars.shape[0]):
        k = cars[r]
        _own_rewards(out, r, k, st, before, rp)
        w, slot = k // n_cars, k % n_cars
        base = w * n_cars
        passing, rear = 0.0, 0.0
        touched, foul = False, False
        on_straight = rp.straight[st.section[k]]
        ck, sk = math.cos(st.yaw[k]), math.sin(st.yaw[k])
        for j in range(n_cars):
            g = base + j
            if j == slot or not st.active[g]:
                continue
            gap_before = along_gap(dist_before[g], dist_before[k], length)
            gap_after = along_gap(dist[g], dist[k], length)
            if (-rp.behind_m <= gap_before <= rp.ahead_m) or (-rp.behind_m <= gap_after <= rp.ahead_m):
                passing += gap_before - gap_after
            if not contact[w, slot, j]:
                continue
            touched = True
            is_ahead = gap_after > 0
            if is_ahead:
                cg, sg = math.cos(st.yaw[g]), math.sin(st.yaw[g])
                dvx = (st.vx[g] * cg - st.vy[g] * sg) - (st.vx[k] * ck - st.vy[k] * sk)
                dvy = (st.vx[g] * sg + st.vy[g] * cg) - (st.vx[k] * sk + st.vy[k] * ck)
                rear += dvx**2 + dvy**2
            closing = closes_in(st.lateral[k], st.lateral[g], _lateral_speed(st, k), _lateral_speed(st, g))
            foul |= fouls(kind[w, slot, j], is_ahead, on_straight, closing)
        out[r, R_PASSING] = 0.0 if rp.passing_off[st.section[k]] else passing
        out[r, R_COLLISION] = -1.0 if touched else 0.0
        out[r, R_REAR_END] = -rear
        out[r, R_UNSPORTING] = -1.0 if foul else 0.0
