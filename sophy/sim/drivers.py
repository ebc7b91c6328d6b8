"""Scripted drivers, batched over every car of a :class:`~sophy.sim.world.World`.

Both emit actions in the agent's own action space, ``[worlds, cars, 2]`` of (steering,
throttle/brake) in [-1, 1], so any car can be handed between a driver and a policy.

- :class:`BuiltinAI` follows the reference racing line at a fraction of the reference speed
  profile (0.9 by default: clearly slower than the limit), with per-car skill noise. It brakes
  for a slower car ahead and moves off the line to pass it.
- :class:`PIDDriver` holds a target lateral offset (left, centre or right of the centre line)
  and a target speed, as the paper's slipstream-training opponents did.

Both steer with the same law: pure pursuit of a point a speed-scaled preview ahead on their path,
with yaw-rate damping and counter-steer in a slide, capped at what the tyres can hold.
"""

from __future__ import annotations

import numpy as np

from sophy.sim.car import GRAVITY
from sophy.sim.dynamics import rotate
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
SLIDE_EASE_RAD = np.deg2rad(2.5)  # side-slip beyond this eases the pedal, to a fifth at twice it
ALONGSIDE_M = 1.0  # a car whose centre is within a car length plus this is alongside
PASS_MAX_CURVATURE = 1 / 250  # the AI pulls out to pass only where the next 2 s are this straight
LANE_GAP_M = 1.0  # the clearance the AI keeps to a car alongside
AI_EDGE_EXTRA_M = 0.5  # the AI keeps this much further from the edges than the racing line does
YIELD_MPS = 2.0  # a car whose line is blocked by a car alongside and ahead drops this far below its speed


def follow_path(
    world: World,
    target_s: np.ndarray,
    target_offset: np.ndarray,
    target_speed: np.ndarray,
) -> np.ndarray:
    """Actions [n, 2] for every car: pure pursuit of a path point, and a speed hold (flat arrays).

    ``target_s``/``target_offset`` give the pursued point (arc length and lateral offset) on the
    path, a preview distance ahead of each car.
    """
    st = world.state
    v = np.maximum(st.speed(), 1.0)
    dyn = world.dyn
    px, py = world.track.position(target_s, target_offset)
    dx, dy = px - st.x, py - st.y
    c, s = np.cos(st.yaw), np.sin(st.yaw)
    ahead, left = rotate(dx, dy, c, -s)  # the target in the car's frame
    ahead = np.maximum(ahead, 1.0)
    kappa = 2.0 * left / (ahead * ahead + left * left)
    # Yaw damping and counter-steer (along the body's side-slip when the rear steps out). Both
    # fade with speed: at 10 Hz a fast car answers within one step, and high gains oscillate.
    fade = np.minimum(1.0, FADE_SPEED / v)
    delta = np.arctan(dyn.L * kappa) - fade * YAW_DAMPING * (st.yaw_rate - v * kappa)
    delta += fade * SLIDE_GAIN * np.arctan2(st.vy, np.maximum(st.vx, 1.0))
    return _controls(world, delta, target_speed)


def follow_line(
    world: World,
    path_offset: np.ndarray,
    path_heading: np.ndarray,
    path_curvature: np.ndarray,
    target_speed: np.ndarray,
) -> np.ndarray:
    """Actions [n, 2] for every car: track a line known at each car's own place (flat arrays).

    ``path_offset`` (m, + left) and ``path_heading`` (world, rad) are the line at the car's arc
    length; ``path_curvature`` is the line's, a little ahead. Steering is the curvature's
    kinematic angle (feed-forward), less the course-angle error to the line and a capped
    correction of the lateral error (a Stanley law, its sideways speed capped), with yaw-rate damping and counter-steer
    that fade with speed. Unlike pure pursuit it does not cut a line that runs along a limit.
    """
    st = world.state
    v = np.maximum(st.speed(), 1.0)
    dyn = world.dyn
    beta = np.arctan2(st.vy, np.maximum(st.vx, 1.0))
    heading_error = np.mod(st.yaw + beta - path_heading + np.pi, 2 * np.pi) - np.pi
    rejoin = np.clip(LATERAL_GAIN * (world.lateral - path_offset), -REJOIN_MPS, REJOIN_MPS)
    lateral = np.arctan(rejoin / (v + 2.0))
    fade = np.minimum(1.0, FADE_SPEED / v)
    # The front tyres' slip at the line's lateral acceleration, as a share of the peak slip.
    load = (dyn.m * GRAVITY + dyn.k_down * v * v) / 4
    grip_share = np.clip(v * v * path_curvature * dyn.m / (dyn.peak_friction(load) * 4 * load), -1.0, 1.0)
    slip = UNDERSTEER_SHARE * grip_share * np.deg2rad(dyn.car.lat_peak_slip_deg)
    delta = np.arctan(dyn.L * path_curvature) + slip - fade * HEADING_GAIN * heading_error - lateral
    delta -= fade * YAW_RATE_GAIN * (st.yaw_rate - v * path_curvature)
    delta += fade * SLIDE_GAIN * beta
    return _controls(world, delta, target_speed)


def _controls(world: World, delta: np.ndarray, target_speed: np.ndarray) -> np.ndarray:
    """Steering (never more than the tyres can hold) and pedal for a road-wheel angle ``delta``:
    the cap is the kinematic angle of the grip-limited curvature plus part of the peak slip
    angle (less at speed)."""
    st = world.state
    dyn = world.dyn
    v = np.maximum(st.speed(), 1.0)
    load = (dyn.m * GRAVITY + dyn.k_down * v * v) / 4
    kappa_max = 0.95 * dyn.peak_friction(load) * 4 * load / dyn.m / (v * v)
    limit = np.arctan(dyn.L * kappa_max) + np.clip(25.0 / v, 0.35, 1.0) * np.deg2rad(dyn.car.lat_peak_slip_deg)
    steer = np.clip(np.clip(delta, -limit, limit) / dyn.max_steer, -1.0, 1.0)
    pedal = np.clip(SPEED_GAIN * (target_speed - st.speed()), -1.0, 1.0)
    # In a slide ease off the pedal, brake or throttle, so the tyres have grip left to catch it.
    beta = np.abs(np.arctan2(st.vy, np.maximum(st.vx, 1.0)))
    pedal *= np.clip(1.0 - (beta - SLIDE_EASE_RAD) / SLIDE_EASE_RAD, 0.2, 1.0)
    return np.stack([steer, pedal], axis=1)


def preview_m(speed: np.ndarray) -> np.ndarray:
    """Pure-pursuit preview distance: short in hairpins, long at speed."""
    return np.clip(0.45 * speed + 3.0, 6.0, 60.0)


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
        self._margin = line_margin_m(world.car) + AI_EDGE_EXTRA_M
        self.base_pace = pace
        self.skill_std = skill_std
        self.line_std_m = line_std_m
        self.rng = np.random.default_rng(seed)
        self.pace = np.full(world.n, pace)
        self.line_bias = np.zeros(world.n)
        self.pass_side = np.zeros(world.n, np.int64)  # +1 passing on the left, -1 right, 0 not passing
        self.resample()

    def resample(self, mask: np.ndarray | None = None, pace: float | None = None) -> None:
        """Draw new skill noise for the masked cars (all by default), around ``pace``."""
        sel = np.ones(self.world.n, bool) if mask is None else np.asarray(mask, bool).reshape(-1)
        k = int(sel.sum())
        base = self.base_pace if pace is None else float(pace)
        self.pace[sel] = np.clip(base + self.skill_std * self.rng.standard_normal(k), 0.1, 1.05)
        self.line_bias[sel] = self.line_std_m * self.rng.standard_normal(k)

    def actions(self) -> np.ndarray:
        w = self.world
        tr = w.track
        st = w.state
        v = st.speed()
        ref = self.ref
        # Look ahead along the line so the speed target leads the braking points.
        s_look = w.s + np.maximum(v, 5.0) * 0.8
        self._line_speed_ahead = self.pace * tr.interp(ref.speed, w.s + np.maximum(v, 5.0) * 2.0)
        reach = np.maximum(v, 5.0)[:, None] * np.linspace(0.0, 2.0, 5)[None, :]
        self._straight_ahead = (np.abs(tr.interp(tr.curvature, w.s[:, None] + reach)) < PASS_MAX_CURVATURE).all(axis=1)
        target_v = self.pace * tr.interp(ref.speed, s_look)
        look = w.s + preview_m(v)
        line_n = tr.interp(ref.offset, look) + self.line_bias
        # Never aim outside the racing line's own margin, on each side.
        lo = self._margin - tr.interp(tr.width_right, look)
        hi = tr.interp(tr.width_left, look) - self._margin
        line_n = np.clip(line_n, lo, hi)
        target_n, target_v = self._traffic(line_n.copy(), target_v)
        target_n = np.clip(target_n, lo, hi)
        # Traffic moves the whole line sideways by what it moved the look-ahead point.
        here_lo = self._margin - tr.interp(tr.width_right, w.s)
        here_hi = tr.interp(tr.width_left, w.s) - self._margin
        path_n = np.clip(tr.interp(ref.offset, w.s) + self.line_bias + (target_n - line_n), here_lo, here_hi)
        heading = tr.interp_angle(ref.heading, w.s)
        kappa = tr.interp(ref.curvature, w.s + 0.1 * np.maximum(v, 5.0))
        actions = follow_line(w, path_n, heading, kappa, target_v)
        # In traffic (passing, holding a lane) pure pursuit of the moved point: it moves across
        # gently, where the line tracker would close the gap to the new line at once.
        in_traffic = np.abs(target_n - line_n) > 0.05
        if in_traffic.any():
            actions = np.where(in_traffic[:, None], follow_path(w, look, target_n, target_v), actions)
        return w.grid(actions)

    def _traffic(self, target_n: np.ndarray, target_v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Brake for a slower car ahead, or pull out to pass it when there is room."""
        w = self.world
        if w.n_cars < 2:
            return target_n, target_v
        L = w.track.length_m
        s, n, v = w.grid(w.s), w.grid(w.lateral), w.grid(w.speed())
        gap = np.mod(s[:, None, :] - s[:, :, None], L)  # [w, i, j]: how far j is ahead of i
        gap = np.where(gap > L / 2, gap - L, gap) - w.car.length_m
        side = n[:, None, :] - n[:, :, None]
        act = w.grid(w.active)
        ahead = (gap > -1.0) & (gap < 40.0) & (np.abs(side) < w.car.width_m + 0.6)
        ahead &= act[:, None, :] & w.pair_mask
        if not ahead.any():
            return target_n, target_v
        gap_m = np.where(ahead, gap, np.inf)
        j = np.argmin(gap_m, axis=2)  # nearest blocking car
        has = np.isfinite(np.take_along_axis(gap_m, j[..., None], 2)[..., 0])
        g = np.take_along_axis(gap, j[..., None], 2)[..., 0]
        vj = np.take_along_axis(v[:, None, :].repeat(w.n_cars, 1), j[..., None], 2)[..., 0]
        nj = np.take_along_axis(n[:, None, :].repeat(w.n_cars, 1), j[..., None], 2)[..., 0]
        tv = w.grid(target_v.copy())
        tn = w.grid(target_n.copy())
        safe = 4.0 + 0.25 * v
        follow = vj + 0.6 * (g - safe)
        tv = np.where(has, np.minimum(tv, follow), tv)
        # Pull out to the side with more room when the car ahead is slower than our target.
        tr = w.track
        wl = tr.interp(tr.width_left, s) - w.car.width_m / 2 - 1.0
        wr = tr.interp(tr.width_right, s) - w.car.width_m / 2 - 1.0
        # Pass only where the line is not braking: never dive off-line into a braking zone.
        # Nor in a bend: off the line at speed in a curve or chicane the car cannot hold it.
        free_ahead = (w.grid(self._line_speed_ahead) >= v - 0.5) & w.grid(self._straight_ahead)
        passing = has & (vj < w.grid(target_v) - 1.0) & (g > 3.0) & free_ahead
        # The side is chosen once per pass (the one with more room), so the line does not flick.
        side_now = np.where((wl - nj) > (nj + wr), 1, -1)
        pass_side = w.grid(self.pass_side)
        pass_side[:] = np.where(passing, np.where(pass_side == 0, side_now, pass_side), 0)
        pass_n = np.where(pass_side > 0, np.minimum(nj + w.car.width_m + 1.0, wl), np.maximum(nj - w.car.width_m - 1.0, -wr))
        tn = np.where(passing, pass_n, tn)
        tn, tv = self._hold_lane(tn, tv, s, n, v, act)
        return tn.reshape(-1), tv.reshape(-1)

    def _hold_lane(self, tn: np.ndarray, tv: np.ndarray, s: np.ndarray, n: np.ndarray, v: np.ndarray,
                   act: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Never steer into a car alongside: with a car overlapping (centres within a car length
        plus ALONGSIDE_M), keep the target at least a car width plus LANE_GAP_M off its side. A
        car whose line is blocked so by a car ahead of it lifts, to tuck in behind."""
        w = self.world
        L = w.track.length_m
        centre_gap = np.mod(s[:, None, :] - s[:, :, None] + L / 2, L) - L / 2  # [w, i, j]
        side = n[:, None, :] - n[:, :, None]
        beside = (np.abs(side) > w.car.width_m + 0.2) & (np.abs(side) < 2 * w.car.width_m + 2 * LANE_GAP_M)
        near = (np.abs(centre_gap) < w.car.length_m + ALONGSIDE_M) & beside
        near &= act[:, None, :] & w.pair_mask
        if not near.any():
            return tn, tv
        keep = w.car.width_m + LANE_GAP_M
        upper = np.where(near & (side > 0), n[:, None, :] - keep, np.inf).min(axis=2)
        lower = np.where(near & (side <= 0), n[:, None, :] + keep, -np.inf).max(axis=2)
        squeezed = lower > upper  # boxed in on both sides: hold the present line
        held = np.where(squeezed, n, np.clip(tn, lower, upper))
        # Blocked by a car ahead (its centre in front): give the corner up.
        blocked_by = near & (centre_gap > 0) & ((side > 0) == (tn > held)[:, :, None])
        blocked = (np.abs(held - tn) > 0.5) & blocked_by.any(axis=2)
        slower = np.where(blocked_by, v[:, None, :], np.inf).min(axis=2) - YIELD_MPS
        return held, np.where(blocked, np.minimum(tv, slower), tv)


class PIDDriver:
    """Holds a lateral offset and a speed: the paper's PID opponents on a set line.

    ``offset_m`` is + left of the centre line; ``speed_mps`` is the target speed. Both can be
    per car (``[worlds, cars]``) or scalars.
    """

    def __init__(self, world: World, offset_m: float | np.ndarray = 0.0, speed_mps: float | np.ndarray = 30.0):
        self.world = world
        self.set_targets(offset_m, speed_mps)

    def set_targets(self, offset_m: float | np.ndarray, speed_mps: float | np.ndarray) -> None:
        shape = (self.world.n_worlds, self.world.n_cars)
        self.offset = np.broadcast_to(np.asarray(offset_m, float), shape).reshape(-1).copy()
        self.speed = np.broadcast_to(np.asarray(speed_mps, float), shape).reshape(-1).copy()

    def actions(self) -> np.ndarray:
        w = self.world
        return w.grid(follow_path(w, w.s + preview_m(w.speed()), self.offset, self.speed))

