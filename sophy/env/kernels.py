"""Compiled observation features and pair rewards (numba, cached on disk): the env's one
implementation of both, on either simulator path (they read the world's arrays in place).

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

import numpy as np
from numba import njit

from sophy.env.layout import (CLIP, F_ACC, F_ANG, F_BRAKE, F_CONTACT, F_HEAD, F_INCL, F_LEFT, F_LOAD, F_NPOS,
                              F_NPRES, F_OFF, F_PROG, F_SLIP, F_SLIPSTREAM, F_STEER, F_THROTTLE, F_VEL, F_WALL)
from sophy.env.race_stats import closes_in, fouls

JIT = dict(cache=True, error_model="numpy", nogil=True, _nrt=False)
@njit(**JIT)
def _standardise(row, mean, inv_std):
    """``clip((x - mean) * inv_std, -CLIP, CLIP)`` over a row, in float32 (a vector loop)."""
    lo, hi = np.float32(-CLIP), np.float32(CLIP)
    for f in range(row.shape[0]):
        x = (row[f] - mean[f]) * inv_std[f]
        row[f] = min(max(x, lo), hi)


@njit(**JIT)
def _scalars(row, o, k, st, wd, tr, tf):
    """The car's own blocks (velocity to heading, the flags and pedals) into ``row``."""
    vx, vy = st[0][k], st[1][k]
    idx = wd[0][k]
    rel = st[3][k] - wd[1][k]
    c_rel, s_rel = math.cos(rel), math.sin(rel)
    slope, bank = tr[0][idx], tr[1][idx]
    v_along = vx * c_rel - vy * s_rel
    blocks = (
        (F_VEL, vx), (F_VEL, vy), (F_VEL, v_along * slope),
        (F_ANG, v_along * tr[2][idx]), (F_ANG, v_along * tr[3][idx]), (F_ANG, st[2][k]),
        (F_ACC, st[4][k]), (F_ACC, st[5][k]), (F_ACC, v_along**2 * tr[3][idx]),
    )
    for b in range(9):  # three (x, y, z) blocks
        row[o[blocks[b][0]] + b % 3] = blocks[b][1]
    for t in range(4):
        row[o[F_LOAD] + t] = st[6][k, t]
        row[o[F_SLIP] + t] = st[7][k, t]
    phase = 2 * np.pi * wd[2][k] / tf[0]
    row[o[F_PROG]] = math.sin(phase)
    row[o[F_PROG] + 1] = math.cos(phase)
    row[o[F_INCL]] = slope * c_rel + bank * s_rel
    row[o[F_INCL] + 1] = bank * c_rel - slope * s_rel
    row[o[F_HEAD]] = s_rel
    row[o[F_HEAD] + 1] = c_rel
    row[o[F_WALL]] = wd[3][k]
    row[o[F_OFF]] = wd[4][k]
    row[o[F_STEER]] = st[8][k]
    row[o[F_THROTTLE]] = st[9][k]
    row[o[F_BRAKE]] = st[10][k]
    row[o[F_SLIPSTREAM]] = wd[5][k]


@njit(**JIT)
def _course(row, o, k, st, wd, tr, lines, frac, tf):
    """The course points of the three lines ahead of car ``k``, egocentric (x, y, z)."""
    inv_fine_ds, lookahead, min_span = tf[1], tf[2], tf[3]
    n_fine = lines.shape[0]
    x, y, yaw = st[11][k], st[12][k], st[3][k]
    z = tr[4][wd[0][k]]
    c, s = math.cos(yaw), math.sin(yaw)
    span = max(lookahead * math.hypot(st[0][k], st[1][k]), min_span)
    s0 = wd[2][k]  # in [0, length) already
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
def _nearby(row, o, k, st, wd, contact, n_cars, max_nearby, rear_m, forward_m, length, order, key):
    """Up to ``max_nearby`` cars from ``rear_m`` behind to ``forward_m`` ahead, nearest first
    (a stable sort on the distance, as ``np.argsort(kind="stable")``), egocentric."""
    w, slot = k // n_cars, k % n_cars
    base = w * n_cars
    dist, active = wd[6], wd[7]
    any_contact = False
    for j in range(n_cars):
        any_contact |= contact[w, slot, j]
        gap = _wrap(dist[base + j] - dist[k], length)
        inside = gap >= -rear_m and gap <= forward_m and active[base + j] and j != slot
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
    ci, si = math.cos(st[3][k]), math.sin(st[3][k])
    vx_k, vy_k = st[0][k] * ci - st[1][k] * si, st[0][k] * si + st[1][k] * ci
    ax_k, ay_k = st[4][k] * ci - st[5][k] * si, st[4][k] * si + st[5][k] * ci
    for q in range(kk):
        j = order[q]
        if key[j] == np.inf:
            continue
        g = base + j
        cj, sj = math.cos(st[3][g]), math.sin(st[3][g])
        pairs = ((st[11][g] - st[11][k], st[12][g] - st[12][k]),
                 (st[0][g] * cj - st[1][g] * sj - vx_k, st[0][g] * sj + st[1][g] * cj - vy_k),
                 (st[4][g] * cj - st[5][g] * sj - ax_k, st[4][g] * sj + st[5][g] * cj - ay_k))
        for b in range(3):
            dx, dy = pairs[b]
            row[o[F_NPOS + b] + 2 * q] = dx * ci + dy * si
            row[o[F_NPOS + b] + 2 * q + 1] = -dx * si + dy * ci
        row[o[F_NPRES] + q] = 1.0


@njit(**JIT)
def features(out, cars, st, wd, tr, tf, lines, frac, contact, starts, mean, inv_std, ti, standardise, order, key):
    """The observation rows of ``cars`` into ``out`` (float32 ``[len(cars), size]``).

    ``st``: (vx, vy, yaw_rate, yaw, ax, ay, tyre_load, slip_angle, steer, throttle, brake, x, y);
    ``wd``: (track_index, track_heading, s, wall_contact, off_course, slipstream, distance_m,
    active); ``tr``: the track's (slope, bank, d bank/ds, d slope/ds, z); ``tf``: (length,
    1 / fine spacing, lookahead_s, min_span_m, rear_m, forward_m); ``ti``: (n_cars,
    max_nearby); ``lines``: the three course lines, finely sampled, ``[m, 3, 3]`` float32; ``order`` and ``key``
    (``[n_cars]``): scratch. With ``standardise`` each value
    becomes ``clip((x - mean) * inv_std, -CLIP, CLIP)`` in float32, as
    ``FeatureComputer.__call__``.
    """
    n_cars, max_nearby = ti[0], ti[1]
    for r in range(cars.shape[0]):
        k = cars[r]
        row = out[r]
        _scalars(row, starts, k, st, wd, tr, tf)
        _course(row, starts, k, st, wd, tr, lines, frac, tf)
        # also the contact flag, and with one car or no slots only that and the zeros
        _nearby(row, starts, k, st, wd, contact, n_cars, max_nearby, tf[4], tf[5], tf[0], order, key)
        if standardise:
            _standardise(row, mean, inv_std)


@njit(**JIT)
def _wrap(d, length):
    """``(d + length / 2) % length - length / 2``, the library's modulo only where it is needed
    (cars more than half a lap apart): inside [0, length) the modulo is the identity."""
    x = d + length / 2
    if not 0.0 <= x < length:
        x = x % length
    return x - length / 2


@njit(**JIT)
def _lateral_speed(st, g):
    rel = st[2][g] - st[3][g]
    return st[0][g] * math.sin(rel) + st[1][g] * math.cos(rel)


@njit(**JIT)
def _own_rewards(out, r, k, st, own, before, off_double, section):
    """The car's own components (progress, the two off-course forms, wall, tyre slip) into
    ``out[r, 0..4]``. ``own`` = (off_course, off_course_time, wall_time, distance_m,
    slip_ratio, slip_angle); ``before`` = the snapshot's (distance_m, off_course_time,
    wall_time)."""
    kph = 3.6 * math.hypot(st[0][k], st[1][k])
    d_off = own[1][k] - before[1][k]
    d_wall = own[2][k] - before[2][k]
    out[r, 0] = 0.0 if own[0][k] else own[3][k] - before[0][k]
    out[r, 1] = -d_off * kph**2
    out[r, 2] = -d_off * kph * (2.0 if off_double[section[k]] else 1.0)
    out[r, 3] = -d_wall * kph**2
    slip = 0.0
    for t in range(4):
        slip += min(abs(own[4][k, t]), 1.0) * abs(own[5][k, t])
    out[r, 4] = -slip


@njit(**JIT)
def rewards(out, cars, n_cars, st, own, before, active, contact, kind, straight, masks, section, lateral, window,
            length):
    """The nine kernel components of ``cars`` into ``out[:, 0..8]`` in ``rewards.KERNEL_COMPONENTS`` order
    (signed as the components), as ``rewards.py`` defines them. ``st`` =
    (vx, vy, yaw, track_heading) of every car; ``own``/``before``: see :func:`_own_rewards`;
    ``window`` = (behind_m, ahead_m); ``straight`` and ``masks`` (off_course_double,
    passing_off): per section."""
    behind, ahead_m = window
    dist_before, dist = before[0], own[3]
    for r in range(cars.shape[0]):
        k = cars[r]
        _own_rewards(out, r, k, st, own, before, masks[0], section)
        w, slot = k // n_cars, k % n_cars
        base = w * n_cars
        passing, rear = 0.0, 0.0
        touched, foul = False, False
        on_straight = straight[section[k]]
        ck, sk = math.cos(st[2][k]), math.sin(st[2][k])
        for j in range(n_cars):
            g = base + j
            if j == slot or not active[g]:
                continue
            gap_before = _wrap(dist_before[g] - dist_before[k], length)
            gap_after = _wrap(dist[g] - dist[k], length)
            if (-behind <= gap_before <= ahead_m) or (-behind <= gap_after <= ahead_m):
                passing += gap_before - gap_after
            if not contact[w, slot, j]:
                continue
            touched = True
            is_ahead = gap_after > 0
            if is_ahead:
                cg, sg = math.cos(st[2][g]), math.sin(st[2][g])
                dvx = (st[0][g] * cg - st[1][g] * sg) - (st[0][k] * ck - st[1][k] * sk)
                dvy = (st[0][g] * sg + st[1][g] * cg) - (st[0][k] * sk + st[1][k] * ck)
                rear += dvx**2 + dvy**2
            closing = closes_in(lateral[k], lateral[g], _lateral_speed(st, k), _lateral_speed(st, g))
            foul |= fouls(kind[w, slot, j], is_ahead, on_straight, closing)
        out[r, 5] = 0.0 if masks[1][section[k]] else passing
        out[r, 6] = -1.0 if touched else 0.0
        out[r, 7] = -rear
        out[r, 8] = -1.0 if foul else 0.0
