"""Scripted drivers, batched over every car of a :class:`~sophy.sim.world.World`, compiled.

Both emit actions in the agent's own action space, ``[worlds, cars, 2]`` of (steering,
throttle/brake) in [-1, 1], so any car can be handed between a driver and a policy.

- :class:`BuiltinAI` follows the reference racing line at a fraction of the reference speed
  profile (0.9 by default: clearly slower than the limit), with per-car skill noise. It brakes
  for a slower car ahead and moves off the line to pass it.
- :class:`PIDDriver` holds a target lateral offset (left, centre or right of the centre line)
  and a target speed, as the paper's slipstream-training opponents did.

Both steer with the same laws (:func:`_follow_path`, :func:`_follow_line`): pure pursuit of a
point a speed-scaled preview ahead, or tracking of a line known at the car's place, with yaw-rate
damping and counter-steer in a slide, capped at what the tyres can hold. Each car's decision is
its own, car by car in numba (the same kernels' conventions as :mod:`sophy.sim.kernel`): it reads
the other cars of its world but nothing another car decided this step. ``NUMBA_DISABLE_JIT=1``
runs them as plain Python.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

from sophy.sim.car import GRAVITY
from sophy.sim.kernel import JIT, along_gap, clamp, interp_at, peak_friction, wrap
from sophy.sim.reference import ReferenceLap, line_margin_m, reference_lap
from sophy.sim.world import World

YAW_DAMPING = 0.05
SLIDE_GAIN = 1.0
FADE_SPEED = 30.0  # above this speed (m/s) the damping terms fade as FADE_SPEED / v
HEADING_GAIN = 0.8  # line tracking: steer per rad of course-angle error
LATERAL_GAIN = 1.5  # line tracking: rejoin the line at this many m/s per m of lateral error...
REJOIN_MPS = 2.0  # ... and never faster across the track than this, so a car rejoins gently
UNDERSTEER_SHARE = 0.5  # line tracking: feed forward this share of the peak slip angle per share of grip used
YAW_RATE_GAIN = 0.1  # line tracking: steer per rad/s of yaw rate off the line's
SPEED_GAIN = 0.6  # pedal per m/s of speed error
SLIDE_EASE_RAD = math.radians(2.5)  # side-slip beyond this eases the pedal, to a fifth at twice it
ALONGSIDE_M = 1.0  # a car whose centre is within a car length plus this is alongside
PASS_MAX_CURVATURE = 1 / 250  # the AI pulls out to pass only where the next 2 s are this straight
LANE_GAP_M = 1.0  # the clearance the AI keeps to a car alongside
AI_EDGE_EXTRA_M = 0.5  # the AI keeps this much further from the edges than the racing line does
YIELD_MPS = 2.0  # a car whose line is blocked by a car alongside and ahead drops this far below its speed
AHEAD_M = 40.0  # a car further ahead than this (bumper to bumper) does not hold the AI up
STRAIGHT_SAMPLES = 5  # the points over the next 2 s at which the line must be straight to pass


#: The track's and the racing line's per-point fields the drivers read, by name (the ``ref_*``
#: fields are the racing line's, zeros for a driver without one), and the lap's length and spacing.
Line = namedtuple("Line", "x y heading curvature width_left width_right ref_offset ref_heading ref_curvature "
                          "ref_speed length_m ds_m")


def line_of(track, ref: ReferenceLap | None) -> Line:
    zeros = np.zeros(track.n_points)
    fields = {"offset": zeros, "heading": zeros, "curvature": zeros, "speed": zeros} if ref is None else {
        "offset": ref.offset, "heading": ref.heading, "curvature": ref.curvature, "speed": ref.speed}
    return Line(x=track.x, y=track.y, heading=track.heading, curvature=track.curvature, width_left=track.width_left,
                width_right=track.width_right, **{f"ref_{k}": np.ascontiguousarray(v, np.float64) for k, v in fields.items()},
                length_m=float(track.length_m), ds_m=float(track.ds_m))


#: The AI's per-car skill and state (flat, the driver's own arrays; ``pass_side`` is +1 passing
#: on the left, -1 right, 0 not passing), its edge margin and its car's size (m).
Skill = namedtuple("Skill", "pace line_bias pass_side margin length width")


# ---------------------------------------------------------------------- the line, sampled
@njit(inline="always", **JIT)
def _at(line, field, s):
    return interp_at(field, s, line.length_m, line.ds_m)


@njit(inline="always", **JIT)
def _angle_at(line, field, s):
    return interp_at(field, s, line.length_m, line.ds_m, True)


@njit(inline="always", **JIT)
def _preview(speed):
    """Pure-pursuit preview distance: short in hairpins, long at speed."""
    return clamp(0.45 * speed + 3.0, 6.0, 60.0)


# ---------------------------------------------------------------------- steering laws
@njit(inline="always", **JIT)
def _controls(k, st, ck, delta, target_speed, out):
    """Steering (never more than the tyres can hold) and pedal of car ``k`` for a road-wheel
    angle ``delta``: the cap is the kinematic angle of the grip-limited curvature plus part of
    the peak slip angle (less at speed)."""
    speed = math.hypot(st.vx[k], st.vy[k])
    v = max(speed, 1.0)
    load = (ck.m * GRAVITY + ck.k_down * v * v) / 4
    kappa_max = 0.95 * peak_friction(ck, load) * 4 * load / ck.m / (v * v)
    limit = math.atan(ck.L * kappa_max) + clamp(25.0 / v, 0.35, 1.0) * ck.lat_peak_slip
    out[k, 0] = clamp(clamp(delta, -limit, limit) / ck.max_steer, -1.0, 1.0)
    pedal = clamp(SPEED_GAIN * (target_speed - speed), -1.0, 1.0)
    # In a slide ease off the pedal, brake or throttle, so the tyres have grip left to catch it.
    beta = abs(math.atan2(st.vy[k], max(st.vx[k], 1.0)))
    out[k, 1] = pedal * clamp(1.0 - (beta - SLIDE_EASE_RAD) / SLIDE_EASE_RAD, 0.2, 1.0)


@njit(inline="always", **JIT)
def _follow_path(k, st, line, ck, target_s, target_offset, target_speed, out):
    """Car ``k``'s actions: pure pursuit of the path point at ``target_s``, ``target_offset`` (a
    preview ahead of the car), and a speed hold."""
    v = max(math.hypot(st.vx[k], st.vy[k]), 1.0)
    psi = _angle_at(line, line.heading, target_s)
    px = _at(line, line.x, target_s) - math.sin(psi) * target_offset
    py = _at(line, line.y, target_s) + math.cos(psi) * target_offset
    dx, dy = px - st.x[k], py - st.y[k]
    c, s = math.cos(st.yaw[k]), math.sin(st.yaw[k])
    ahead = max(dx * c - dy * -s, 1.0)  # the target in the car's frame
    left = dx * -s + dy * c
    kappa = 2.0 * left / (ahead * ahead + left * left)
    # Yaw damping and counter-steer (along the body's side-slip when the rear steps out). Both
    # fade with speed: at 10 Hz a fast car answers within one step, and high gains oscillate.
    fade = min(1.0, FADE_SPEED / v)
    delta = math.atan(ck.L * kappa) - fade * YAW_DAMPING * (st.yaw_rate[k] - v * kappa)
    delta += fade * SLIDE_GAIN * math.atan2(st.vy[k], max(st.vx[k], 1.0))
    _controls(k, st, ck, delta, target_speed, out)


@njit(inline="always", **JIT)
def _follow_line(k, st, ck, path_offset, path_heading, path_curvature, target_speed, out):
    """Car ``k``'s actions tracking a line known at its own place: ``path_offset`` (m, + left) and
    ``path_heading`` (world, rad) at its arc length, ``path_curvature`` a little ahead.

    Steering is the curvature's kinematic angle (feed-forward), less the course-angle error to
    the line and a capped correction of the lateral error (a Stanley law, its sideways speed
    capped), with yaw-rate damping and counter-steer that fade with speed. Unlike pure pursuit
    it does not cut a line that runs along a limit."""
    v = max(math.hypot(st.vx[k], st.vy[k]), 1.0)
    beta = math.atan2(st.vy[k], max(st.vx[k], 1.0))
    heading_error = (st.yaw[k] + beta - path_heading + math.pi) % (2 * math.pi) - math.pi
    rejoin = clamp(LATERAL_GAIN * (st.lateral[k] - path_offset), -REJOIN_MPS, REJOIN_MPS)
    lateral = math.atan(rejoin / (v + 2.0))
    fade = min(1.0, FADE_SPEED / v)
    # The front tyres' slip at the line's lateral acceleration, as a share of the peak slip.
    load = (ck.m * GRAVITY + ck.k_down * v * v) / 4
    grip_share = clamp(v * v * path_curvature * ck.m / (peak_friction(ck, load) * 4 * load), -1.0, 1.0)
    slip = UNDERSTEER_SHARE * grip_share * ck.lat_peak_slip
    delta = math.atan(ck.L * path_curvature) + slip - fade * HEADING_GAIN * heading_error - lateral
    delta -= fade * YAW_RATE_GAIN * (st.yaw_rate[k] - v * path_curvature)
    delta += fade * SLIDE_GAIN * beta
    _controls(k, st, ck, delta, target_speed, out)


@njit(**JIT)
def pid_actions(st, line, ck, cars, offset, speed, out):
    """The PID drivers' actions for ``cars``: pursue ``offset`` a preview ahead at ``speed``."""
    for k in cars:
        _follow_path(k, st, line, ck, st.s[k] + _preview(math.hypot(st.vx[k], st.vy[k])), offset[k], speed[k], out)


# ---------------------------------------------------------------------- the built-in AI
@njit(inline="always", **JIT)
def _blocking(gap, side, width):
    """Whether a car ``gap`` m ahead (bumper to bumper) and ``side`` m across is in the way."""
    return gap > -1.0 and gap < AHEAD_M and abs(side) < width + 0.6


@njit(inline="always", **JIT)
def _bumper_gap(s_i, s_j, length_m, car_length):
    """How far car j is ahead of car i along the lap, bumper to bumper (negative: behind)."""
    gap = wrap(s_j - s_i, length_m)
    if gap > length_m / 2:
        gap -= length_m
    return gap - car_length


@njit(**JIT)
def _anyone_blocked(st, sk, n_worlds, n_cars, length_m):
    """Whether any car of any world has a car in the way: without one the AI skips its traffic
    rules for everyone this step (and keeps its passing sides)."""
    for w in range(n_worlds):
        for i in range(n_cars):
            gi = w * n_cars + i
            for j in range(n_cars):
                gj = w * n_cars + j
                if j != i and st.active[gj] and _blocking(_bumper_gap(st.s[gi], st.s[gj], length_m, sk.length),
                                                          st.lateral[gj] - st.lateral[gi], sk.width):
                    return True
    return False


@njit(inline="always", **JIT)
def _pass_or_follow(gi, base, n_cars, st, line, sk, target_n, target_v, free_ahead):
    """Brake for a slower car ahead, or pull out to pass it when there is room: car ``gi``'s
    target offset and speed."""
    s_i, n_i = st.s[gi], st.lateral[gi]
    v_i = math.hypot(st.vx[gi], st.vy[gi])
    best, jn = np.inf, -1
    for j in range(n_cars):  # the nearest car in the way (the first on ties)
        gj = base + j
        gap = _bumper_gap(s_i, st.s[gj], line.length_m, sk.length)
        if gj != gi and st.active[gj] and _blocking(gap, st.lateral[gj] - n_i, sk.width) and gap < best:
            best, jn = gap, gj
    tn, tv = target_n, target_v
    passing = False
    if jn >= 0:
        vj, nj = math.hypot(st.vx[jn], st.vy[jn]), st.lateral[jn]
        tv = min(tv, vj + 0.6 * (best - (4.0 + 0.25 * v_i)))
        # Pull out to the side with more room when the car ahead is slower than our target.
        wl = _at(line, line.width_left, s_i) - sk.width / 2 - 1.0
        wr = _at(line, line.width_right, s_i) - sk.width / 2 - 1.0
        passing = vj < target_v - 1.0 and best > 3.0 and free_ahead
        if passing:
            # The side is chosen once per pass (the one with more room), so the line does not flick.
            if sk.pass_side[gi] == 0:
                sk.pass_side[gi] = 1 if (wl - nj) > (nj + wr) else -1
            tn = min(nj + sk.width + 1.0, wl) if sk.pass_side[gi] > 0 else max(nj - sk.width - 1.0, -wr)
    if not passing:
        sk.pass_side[gi] = 0
    return tn, tv


@njit(inline="always", **JIT)
def _hold_lane(gi, base, n_cars, st, line, sk, tn, tv):
    """Never steer into a car alongside: with a car overlapping (centres within a car length
    plus ALONGSIDE_M), keep the target at least a car width plus LANE_GAP_M off its side. A car
    whose line is blocked so by a car ahead of it lifts, to tuck in behind."""
    s_i, n_i = st.s[gi], st.lateral[gi]
    keep = sk.width + LANE_GAP_M
    upper, lower = np.inf, -np.inf
    for j in range(n_cars):
        gj = base + j
        side = st.lateral[gj] - n_i
        if gj != gi and st.active[gj] and _alongside(along_gap(st.s[gj], s_i, line.length_m), side, sk):
            if side > 0:
                upper = min(upper, st.lateral[gj] - keep)
            else:
                lower = max(lower, st.lateral[gj] + keep)
    if lower > upper:  # boxed in on both sides: hold the present line
        held = n_i
    else:
        held = min(max(tn, lower), upper)
    if not abs(held - tn) > 0.5:
        return held, tv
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
    return held, tv


@njit(inline="always", **JIT)
def _alongside(centre_gap, side, sk):
    beside = abs(side) > sk.width + 0.2 and abs(side) < 2 * sk.width + 2 * LANE_GAP_M
    return abs(centre_gap) < sk.length + ALONGSIDE_M and beside


@njit(**JIT)
def ai_actions(st, line, ck, sk, n_worlds, n_cars, cars, out):
    """The built-in AI's actions for ``cars`` (flat indices) into ``out[n, 2]``."""
    traffic = n_cars > 1 and _anyone_blocked(st, sk, n_worlds, n_cars, line.length_m)
    for k in cars:
        s, v = st.s[k], math.hypot(st.vx[k], st.vy[k])
        v5 = max(v, 5.0)
        pace = sk.pace[k]
        # Look ahead along the line so the speed target leads the braking points.
        target_v = pace * _at(line, line.ref_speed, s + v5 * 0.8)
        look = s + _preview(v)
        lo = sk.margin - _at(line, line.width_right, look)  # never aim outside the line's own margin
        hi = _at(line, line.width_left, look) - sk.margin
        line_n = clamp(_at(line, line.ref_offset, look) + sk.line_bias[k], lo, hi)
        target_n = line_n
        if traffic:
            # Pass only where the line is not braking: never dive off-line into a braking zone.
            # Nor in a bend: off the line at speed in a curve or chicane the car cannot hold it.
            free_ahead = pace * _at(line, line.ref_speed, s + v5 * 2.0) >= v - 0.5
            for q in range(STRAIGHT_SAMPLES):
                free_ahead = free_ahead and abs(_at(line, line.curvature, s + v5 * (0.5 * q))) < PASS_MAX_CURVATURE
            base = (k // n_cars) * n_cars
            target_n, target_v = _pass_or_follow(k, base, n_cars, st, line, sk, target_n, target_v, free_ahead)
            target_n, target_v = _hold_lane(k, base, n_cars, st, line, sk, target_n, target_v)
        target_n = clamp(target_n, lo, hi)
        if abs(target_n - line_n) > 0.05:
            # In traffic (passing, holding a lane) pure pursuit of the moved point: it moves across
            # gently, where the line tracker would close the gap to the new line at once.
            _follow_path(k, st, line, ck, look, target_n, target_v, out)
        else:
            # Traffic moves the whole line sideways by what it moved the look-ahead point.
            here_lo = sk.margin - _at(line, line.width_right, s)
            here_hi = _at(line, line.width_left, s) - sk.margin
            path_n = clamp(_at(line, line.ref_offset, s) + sk.line_bias[k] + (target_n - line_n), here_lo, here_hi)
            kappa = _at(line, line.ref_curvature, s + 0.1 * v5)
            _follow_line(k, st, ck, path_n, _angle_at(line, line.ref_heading, s), kappa, target_v, out)


def _cars(world: World, cars) -> np.ndarray:
    return np.arange(world.n) if cars is None else np.asarray(cars, np.int64).reshape(-1)


class BuiltinAI:
    """The game's built-in AI: a line follower that is clearly slower than the limit.

    Args:
        world: the world whose cars it may drive.
        pace: fraction of the reference speed profile (default: the track's ``ai_pace``, 0.9
            unless the track says otherwise).
        skill_std: per-car standard deviation of the pace (sampled at :meth:`resample`).
        line_std_m: per-car standard deviation of a lateral bias off the racing line.
        seed: RNG seed of the skill noise.
    """

    def __init__(
        self,
        world: World,
        pace: float | None = None,
        skill_std: float = 0.015,
        line_std_m: float = 0.3,
        seed: int = 0,
        ref: ReferenceLap | None = None,
    ):
        pace = world.track.ai_pace if pace is None else float(pace)
        if not 0.1 <= pace <= 1.05:
            raise ValueError(f"pace must be in [0.1, 1.05], got {pace}")
        self.world = world
        self.ref = ref or reference_lap(world.track, world.car)
        self.base_pace = pace
        self.skill_std = skill_std
        self.line_std_m = line_std_m
        self.rng = np.random.default_rng(seed)
        self.pace = np.full(world.n, pace)
        self.line_bias = np.zeros(world.n)
        self.pass_side = np.zeros(world.n, np.int64)  # +1 passing on the left, -1 right, 0 not passing
        self._line = line_of(world.track, self.ref)
        self._skill = Skill(pace=self.pace, line_bias=self.line_bias, pass_side=self.pass_side,
                            margin=line_margin_m(world.car) + AI_EDGE_EXTRA_M, length=world.car.length_m,
                            width=world.car.width_m)
        self._out = np.zeros((world.n, 2))
        self.resample()

    def resample(self, mask: np.ndarray | None = None, pace: float | None = None) -> None:
        """Draw new skill noise for the masked cars (all by default), around ``pace``."""
        sel = np.ones(self.world.n, bool) if mask is None else np.asarray(mask, bool).reshape(-1)
        k = int(sel.sum())
        base = self.base_pace if pace is None else float(pace)
        self.pace[sel] = np.clip(base + self.skill_std * self.rng.standard_normal(k), 0.1, 1.05)
        self.line_bias[sel] = self.line_std_m * self.rng.standard_normal(k)

    def actions(self, cars: np.ndarray | None = None) -> np.ndarray:
        """Actions ``[worlds, cars, 2]`` of the cars ``cars`` (flat indices; all by default),
        zeros for the others."""
        w = self.world
        self._out[:] = 0.0
        ai_actions(w.arrays, self._line, w.consts, self._skill, w.n_worlds, w.n_cars, _cars(w, cars), self._out)
        return w.grid(self._out.copy())


class PIDDriver:
    """Holds a lateral offset and a speed: the paper's PID opponents on a set line.

    ``offset_m`` is + left of the centre line; ``speed_mps`` is the target speed. Both can be
    per car (``[worlds, cars]``) or scalars.
    """

    def __init__(self, world: World, offset_m: float | np.ndarray = 0.0, speed_mps: float | np.ndarray = 30.0):
        self.world = world
        self._line = line_of(world.track, None)
        self.set_targets(offset_m, speed_mps)

    def set_targets(self, offset_m: float | np.ndarray, speed_mps: float | np.ndarray) -> None:
        shape = (self.world.n_worlds, self.world.n_cars)
        self.offset = np.broadcast_to(np.asarray(offset_m, float), shape).reshape(-1).copy()
        self.speed = np.broadcast_to(np.asarray(speed_mps, float), shape).reshape(-1).copy()

    def actions(self, cars: np.ndarray | None = None) -> np.ndarray:
        """Actions ``[worlds, cars, 2]`` of ``cars`` (all by default), zeros for the others."""
        w = self.world
        out = np.zeros((w.n, 2))
        pid_actions(w.arrays, self._line, w.consts, _cars(w, cars), self.offset, self.speed, out)
        return w.grid(out)
