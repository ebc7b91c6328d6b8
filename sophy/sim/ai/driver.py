"""The built-in AI and the PID drivers, batched over every car of a world (the package says how
they drive)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sophy.sim.ai.line import Skill, angle_at, at, bias_at, preview, line_of
from sophy.sim.ai.speed import CLOSING_MARGIN, FEEDBACK_DECEL, SPEED_LEAD_S, speed_law
from sophy.sim.ai.steering import follow_line, pid_actions
from sophy.sim.ai.traffic import hold_lane, pass_or_follow
from sophy.sim.kernel import JIT, clamp
from sophy.sim.reference import ReferenceLap, line_margin_m, reference_lap
from sophy.sim.world import World

PASS_MAX_CURVATURE = 1 / 250  # the AI pulls out to pass only where the next 2 s are this straight
AI_EDGE_EXTRA_M = 0.25  # the AI keeps this much further from the edges than the racing line does
STRAIGHT_SAMPLES = 5  # the points over the next 2 s at which the line must be straight to pass


@njit(**JIT)
def ai_actions(st, line, ck, sk, n_worlds, n_cars, cars, out):
    """The built-in AI's actions for ``cars`` (flat indices) into ``out[n, 2]``."""
    # The traffic rules apply to every car in a world of several, whether or not any is blocked:
    # a car out of the wake of the one it passes is blocked by nobody and must still hold its lane.
    # Ghost worlds (time trials) have no traffic: their cars pass through each other unseen.
    for k in cars:
        traffic = n_cars > 1 and not sk.ghost[k // n_cars]
        s, v = st.s[k], math.hypot(st.vx[k], st.vy[k])
        v5 = max(v, 5.0)
        pace = sk.pace[k]
        speeds = line.ref_speed[sk.profile[k]]
        # The speed profile a step ahead, and its acceleration over the step (d(v^2)/2ds).
        s_lead = s + v5 * SPEED_LEAD_S
        profile_v = pace * at(line, speeds, s_lead)
        ahead_v = pace * at(line, speeds, s_lead + v5 * 0.1)
        accel_ff = (ahead_v * ahead_v - profile_v * profile_v) / (2.0 * v5 * 0.1)
        target_v = profile_v
        look = s + preview(v)
        lo = sk.margin - at(line, line.width_right, look)  # never aim outside the line's own margin
        hi = at(line, line.width_left, look) - sk.margin
        line_n = clamp(at(line, line.ref_offset, look) + bias_at(line, sk.line_bias[k], look), lo, hi)
        target_n = line_n
        decel_need = 0.0
        lane_lo, lane_hi = -np.inf, np.inf
        if traffic:
            # Pass only where the line is not braking: never dive off-line into a braking zone.
            # Nor in a bend: off the line at speed in a curve or chicane the car cannot hold it.
            straight_ahead = True
            for q in range(STRAIGHT_SAMPLES):
                straight_ahead = straight_ahead and abs(at(line, line.curvature, s + v5 * (0.5 * q))) < PASS_MAX_CURVATURE
            free_ahead = straight_ahead and pace * at(line, speeds, s + v5 * 2.0) >= v - 0.5
            base = (k // n_cars) * n_cars
            target_n, target_v, decel_need = pass_or_follow(k, base, n_cars, st, line, sk, target_n, target_v,
                                                            free_ahead)
            target_n, target_v, lane_lo, lane_hi = hold_lane(k, base, n_cars, st, line, sk, target_n, target_v,
                                                             straight_ahead)
        target_n = clamp(target_n, lo, hi)
        # Traffic that slows the car sets its own speed: the profile's acceleration is not fed then.
        pedal = speed_law(k, st, ck, target_v, accel_ff if target_v >= profile_v else min(accel_ff, 0.0),
                          max(FEEDBACK_DECEL, CLOSING_MARGIN * decel_need))
        # Traffic (passing, holding a lane) moves the whole line sideways by what it moved the
        # look-ahead point; the line tracker rejoins it at no more than REJOIN_MPS across.
        here_lo = sk.margin - at(line, line.width_right, s)
        here_hi = at(line, line.width_left, s) - sk.margin
        moved_n = at(line, line.ref_offset, s) + bias_at(line, sk.line_bias[k], s) + (target_n - line_n)
        # The lane a car alongside leaves holds here too, not only at the look-ahead point; the
        # track's edges hold over it (a car squeezed there lifts, in hold_lane, rather than leave).
        path_n = clamp(moved_n, lane_lo, lane_hi) if lane_lo <= lane_hi else st.lateral[k]
        held = abs(path_n - moved_n) > 0.05
        path_n = clamp(path_n, here_lo, here_hi)
        if held:
            # A path held off a car alongside runs along the track, not across it with the racing
            # line, at a curvature of k / (1 - k n) at ``n`` m off the centre line (tighter inside).
            centre = at(line, line.curvature, s + 0.1 * v5)
            heading, kappa = angle_at(line, line.heading, s), centre / max(1.0 - centre * path_n, 0.2)
        else:
            heading, kappa = angle_at(line, line.ref_heading, s), at(line, line.ref_curvature, s + 0.1 * v5)
        follow_line(k, st, ck, path_n, heading, kappa, st.step_yaw_rate[k], pedal, out)


#: The limit profile a :class:`BuiltinAI` drives when given none, per (track, car): the package
#: sets it to the AI's learned limit (:func:`sophy.sim.ai.limits.ai_limit`), whose practice laps
#: drive this class; None drives the reference lap's own profile.
default_speed = None


def _cars(world: World, cars) -> np.ndarray:
    return np.arange(world.n) if cars is None else np.asarray(cars, np.int64).reshape(-1)


class BuiltinAI:
    """The game's built-in AI: a racer on the reference line at a fraction of its speed
    (the module docstring says how it drives).

    Args:
        world: the world whose cars it may drive.
        pace: fraction of the reference speed profile (default: the track's ``ai_pace``, 0.88
            unless the track says otherwise).
        skill_std: per-car standard deviation of the pace (sampled at :meth:`resample`).
        line_std_m: per-car standard deviation of a lateral bias off the racing line.
        seed: RNG seed of the skill noise.
        speed: the limit speed profile that ``pace`` scales, per track point (m/s): by default
            the AI's own, learned on its laps (:func:`sophy.sim.ai.limits.ai_limit`); a
            ``[profiles, points]`` array gives car ``k`` the row ``profile[k]`` (default 0).
    """

    def __init__(
        self,
        world: World,
        pace: float | None = None,
        skill_std: float = 0.015,
        line_std_m: float = 0.3,
        seed: int = 0,
        ref: ReferenceLap | None = None,
        speed: np.ndarray | None = None,
        profile: np.ndarray | None = None,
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
        if speed is None:
            speed = self.ref.speed if default_speed is None else default_speed(world.track, world.car)
        self._line = line_of(world.track, self.ref, speed)
        self.profile = np.zeros(world.n, np.int64) if profile is None else np.asarray(profile, np.int64).reshape(world.n)
        if not 0 <= self.profile.min() <= self.profile.max() < len(self._line.ref_speed):
            raise ValueError("profile: a car's row must index the speed profiles")
        self._skill = Skill(pace=self.pace, line_bias=self.line_bias, pass_side=self.pass_side,
                            margin=line_margin_m(world.car) + AI_EDGE_EXTRA_M, length=world.car.length_m,
                            width=world.car.width_m, ghost=world.ghost, profile=self.profile)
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
