"""Race statistics, defined once: what rollout evals, selection races, ``sophy race`` and the
benches count.

:class:`RaceStats` follows every car of a :class:`~sophy.sim.world.World`, one call of
:meth:`RaceStats.update` per step, and counts per car:

- ``collisions``: contact onsets. A collision starts when a car touches any other car after at
  least ``quiet_s`` without contact, and lasts until it has been ``quiet_s`` clear again, so
  rubbing that flickers from step to step is one collision.
- ``at_fault_collisions``: collisions in which the car broke the unsporting rule of docs/paper.md §4
  (:func:`fouls`) within their first ``fault_window_s``: who caused a contact is decided
  as it starts, not by how the cars part. Each collision is at fault at most once, so
  ``at_fault_collisions <= collisions`` by construction. The rule is :func:`fouls`, which the
  reward kernel uses too.
- ``passes``: another car overtaken (by centre-line distance) and kept behind for ``hold_s``;
  ``clean_passes``: those with no at-fault contact by the passer from ``hold_s`` before the
  pass until it is held. A place is gained against the order last held for ``hold_s``: a
  car passed back before ``hold_s`` was not passed, nor did it pass on taking its place back.
- ``off_course_s`` and ``wall_s``: time off course and against a wall.

The price of a foul is defined here too, so the stewards' decision and the reward's ``foul``
component are one rule: at the onset of a collision the statistics record its closing speed (the
relative velocity of the two cars along the line between their centres, in the step before
they touched) and the car it is with, and when the collision becomes the car's fault
``last_fault_charge_s`` holds what :class:`FoulPrice` charges for it, once.

Cars that are not active (parked, finished, retired) and cars of ghost worlds (time trials)
take no part in passes. :func:`standings` ranks a race (finishers by time, then the rest by
distance), and :class:`LeaderClock` gives each car's gap to the leader as a timing screen does:
the time since the first car passed the distance the car is at now. The gap needs no speed, so a
car braking for a corner or a leader parked at the flag does not spike it, and a car keeps its
last gap once it has finished or retired.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from sophy.sim.dynamics import rotate
from sophy.sim.kernel import along_gap
from sophy.sim.world import CONTACT_FRONT, CONTACT_REAR, CONTACT_SIDE, STEP_DT, World

QUIET_S = 1.0
HOLD_S = 2.0
FAULT_WINDOW_S = 0.3
NEVER = -(10**9)

#: The stewards' verdicts on an at-fault collision, by its closing speed.
LIGHT_CONTACT, COLLISION, HEAVY_COLLISION = "light_contact", "collision", "heavy_collision"


@dataclass(frozen=True)
class FoulPrice:
    """What an at-fault collision costs, by its closing speed: under ``warn_below_mps`` a light
    contact (a warning, no time); from ``heavy_mps`` a heavy collision (``heavy_s``); in between
    a collision (``collision_s``). The stewards serve it as race time; the reward's ``foul``
    component charges the same seconds."""

    warn_below_mps: float = 1.0
    heavy_mps: float = 4.0
    collision_s: float = 2.0
    heavy_s: float = 5.0

    def verdict(self, closing_mps: float) -> tuple[str, float]:
        """The verdict and its penalty (s) for one at-fault collision."""
        if closing_mps < self.warn_below_mps:
            return LIGHT_CONTACT, 0.0
        if closing_mps >= self.heavy_mps:
            return HEAVY_COLLISION, self.heavy_s
        return COLLISION, self.collision_s

    def charge_s(self, closing_mps: np.ndarray) -> np.ndarray:
        """:meth:`verdict`'s penalty, elementwise."""
        v = np.asarray(closing_mps, float)
        return np.array([self.verdict(float(x))[1] for x in v.ravel()]).reshape(v.shape)


@njit(cache=True, nogil=True)
def fouls(kind: int, ahead: bool, on_straight: bool, closing: bool) -> bool:
    """The unsporting rule for one contact of a car with another: on a straight, the contact is
    the car's fault when it rear-ends the other (its front touches a car ahead) or side-swipes it
    (side contact while ``closing``: see :func:`closes_in`); in a curve or chicane, any contact
    except being rear-ended (its rear touched by a car behind). ``kind``: the car's part that
    touches the other (``CONTACT_FRONT``, ``CONTACT_SIDE``, ``CONTACT_REAR``); ``ahead``: the
    other car is ahead. The env's reward kernel and the race statistics both judge with it."""
    if on_straight:
        return (kind == CONTACT_FRONT and ahead) or (kind == CONTACT_SIDE and closing)
    return not (kind == CONTACT_REAR and not ahead)


@njit(cache=True, nogil=True)
def closes_in(lateral_i: float, lateral_j: float, vlat_i: float, vlat_j: float) -> bool:
    """Car i moves towards car j across the track at least as fast as j towards i (lateral
    offsets in m, lateral speeds in m/s, + to the left)."""
    d = lateral_j - lateral_i
    towards = 1.0 if d > 0 else (-1.0 if d < 0 else 0.0)
    return towards * vlat_i >= -towards * vlat_j


@njit(cache=True, nogil=True)
def _fouled(contact, kind, d, lateral, vlat, section, straight, length, out):
    """Per car: it broke the unsporting rule against a car it touched this step (``d``: the cars'
    distances, ``vlat``: their speeds across the track)."""
    n_worlds, n_cars = contact.shape[0], contact.shape[1]
    for w in range(n_worlds):
        for i in range(n_cars):
            gi = w * n_cars + i
            out[gi] = False
            for j in range(n_cars):
                gj = w * n_cars + j
                if contact[w, i, j] and fouls(kind[w, i, j], along_gap(d[gj], d[gi], length) > 0, straight[section[gi]],
                                              closes_in(lateral[gi], lateral[gj], vlat[gi], vlat[gj])):
                    out[gi] = True


@njit(cache=True, nogil=True)
def _onset_closing(onset, contact, prev_pos, prev_vel, closing, other):
    """Each new collision's closing speed (the relative velocity along the line between the
    centres, the step before), with the car it closed on fastest (the first on ties)."""
    n_cars = contact.shape[1]
    for gi in range(onset.shape[0]):
        if not onset[gi]:
            continue
        w, i = gi // n_cars, gi % n_cars
        best, arg = -np.inf, -1
        for j in range(n_cars):
            if contact[w, i, j]:
                gj = w * n_cars + j
                gx, gy = prev_pos[gj, 0] - prev_pos[gi, 0], prev_pos[gj, 1] - prev_pos[gi, 1]
                rx, ry = prev_vel[gi, 0] - prev_vel[gj, 0], prev_vel[gi, 1] - prev_vel[gj, 1]
                c = (rx * gx + ry * gy) / max(math.hypot(gx, gy), 1e-6)
                if c > best:
                    best, arg = c, gj
        closing[gi] = best if arg >= 0 else 0.0
        other[gi] = arg


@njit(cache=True, nogil=True)
def _count(t, quiet, window, touching, fouled, last_contact, onset_step, episode_fault, last_foul, collisions,
           at_fault, onset, new_fault, off_s, wall_s, off_time, wall_time, prev_off, prev_wall):
    """One step's collisions (an onset after ``quiet`` steps clear; at fault when the car broke
    the rule within ``window`` steps of its onset) and off-course and wall time, per car."""
    for g in range(touching.shape[0]):
        onset[g] = touching[g] and t - last_contact[g] > quiet
        if onset[g]:
            collisions[g] += 1
            episode_fault[g] = False
            onset_step[g] = t
        new_fault[g] = fouled[g] and not episode_fault[g] and t - onset_step[g] < window
        at_fault[g] += new_fault[g]
        episode_fault[g] |= fouled[g]
        if touching[g]:
            last_contact[g] = t
        if fouled[g]:
            last_foul[g] = t
        off_s[g] += max(off_time[g] - prev_off[g], 0.0)
        wall_s[g] += max(wall_time[g] - prev_wall[g], 0.0)
        prev_off[g] = off_time[g]
        prev_wall[g] = wall_time[g]


@njit(cache=True, nogil=True)
def _count_passes(t, hold, d, active, ghost, last_foul, settled, pass_start, pass_fault, passes, clean, held):
    """One step's passes: a car that went ahead of another (by distance) and stayed ahead for
    ``hold`` steps passed it, cleanly unless it fouled within ``hold`` steps before going ahead
    or while ahead. ``held`` is ``[cars, cars]`` scratch."""
    n_worlds, n_cars = settled.shape[0], settled.shape[1]
    for w in range(n_worlds):
        any_held = False
        for i in range(n_cars):
            gi = w * n_cars + i
            for j in range(n_cars):
                gj = w * n_cars + j
                held[i, j] = False
                changed = (i != j and active[gi] and active[gj] and not ghost[w] and d[gi] > d[gj]
                           and not settled[w, i, j])
                if not changed:
                    pass_start[w, i, j] = NEVER
                    continue
                if pass_start[w, i, j] == NEVER:
                    pass_start[w, i, j] = t
                    pass_fault[w, i, j] = t - last_foul[gi] <= hold
                else:
                    pass_fault[w, i, j] |= last_foul[gi] == t
                if t - pass_start[w, i, j] >= hold:
                    held[i, j] = True
                    any_held = True
                    passes[gi] += 1
                    clean[gi] += not pass_fault[w, i, j]
        if any_held:
            for i in range(n_cars):
                for j in range(n_cars):
                    if held[i, j]:
                        settled[w, i, j] = True
                        pass_start[w, i, j] = NEVER
                    if held[j, i]:
                        settled[w, i, j] = False


class RaceStats:
    """Per-car race statistics of every car of ``world``, updated after each step."""

    FIELDS = ("collisions", "at_fault_collisions", "passes", "clean_passes", "off_course_s", "wall_s")

    def __init__(self, world: World, quiet_s: float = QUIET_S, hold_s: float = HOLD_S,
                 fault_window_s: float = FAULT_WINDOW_S, price: FoulPrice | None = None):
        self.world = world
        self.price = price or FoulPrice()
        self.quiet = max(1, int(round(quiet_s / STEP_DT)))
        self.fault_window = max(1, int(round(fault_window_s / STEP_DT)))
        self.hold = max(1, int(round(hold_s / STEP_DT)))
        n, w, c = world.n, world.n_worlds, world.n_cars
        self.t = 0
        for name in self.FIELDS:
            setattr(self, name, np.zeros(n, np.float64 if name.endswith("_s") else np.int64))
        self.last_contact = np.full(n, NEVER)
        self.onset_step = np.full(n, NEVER)
        self.last_foul = np.full(n, NEVER)
        self.episode_fault = np.zeros(n, bool)
        self.last_onset = np.zeros(n, bool)  # the last step counted: a collision started...
        self.last_new_fault = np.zeros(n, bool)  # ...a collision became the car's fault
        self.last_fault_charge_s = np.zeros(n)  # ...and what it costs (FoulPrice), else 0
        self.onset_closing = np.zeros(n)  # closing speed at the onset of the car's current collision (m/s)
        self.onset_other = np.full(n, -1)  # the other car of that onset (flat index), -1 if none
        self.prev_pos = np.zeros((n, 2))  # world-frame position and velocity after the step before
        self.prev_vel = np.zeros((n, 2))
        self.prev_off = world.off_course_time.copy()
        self.prev_wall = world.wall_time.copy()
        self.settled = np.zeros((w, c, c), bool)  # [w, i, j]: i ahead of j in the order held
        self.pass_start = np.full((w, c, c), NEVER)  # i went ahead of j at this step (pending)
        self.pass_fault = np.zeros((w, c, c), bool)
        self._held = np.zeros((c, c), bool)
        self._fouled = np.zeros(n, bool)
        self.reset(np.ones(n, bool))

    def reset(self, cars: np.ndarray) -> None:
        """Zero the statistics of the flat cars selected by the mask ``cars`` (new launches)."""
        sel = np.asarray(cars, bool).reshape(-1)
        for name in self.FIELDS:
            getattr(self, name)[sel] = 0
        self.last_contact[sel] = NEVER
        self.onset_step[sel] = NEVER
        self.last_foul[sel] = NEVER
        self.episode_fault[sel] = False
        self.prev_off[sel] = self.world.off_course_time[sel]
        self.prev_wall[sel] = self.world.wall_time[sel]
        self.onset_closing[sel] = 0.0
        self.onset_other[sel] = -1
        self.last_fault_charge_s[sel] = 0.0
        self._remember(sel)
        grid = self.world.grid(sel)
        pair = grid[:, :, None] | grid[:, None, :]
        self.settled[pair] = self._ahead_now()[pair]
        self.pass_start[pair] = NEVER
        self.pass_fault[pair] = False

    def _remember(self, sel: np.ndarray | None = None) -> None:
        """The world-frame position and velocity of the selected cars (all by default): the step
        before the next."""
        st = self.world.state
        if sel is None:  # every car, each step: written in place
            self.prev_pos[:, 0], self.prev_pos[:, 1] = st.x, st.y
            self.prev_vel[:, 0], self.prev_vel[:, 1] = rotate(st.vx, st.vy, np.cos(st.yaw), np.sin(st.yaw))
            return
        self.prev_pos[sel] = np.stack([st.x[sel], st.y[sel]], axis=1)
        self.prev_vel[sel] = np.stack(rotate(st.vx[sel], st.vy[sel], np.cos(st.yaw[sel]), np.sin(st.yaw[sel])), axis=1)

    def _ahead_now(self) -> np.ndarray:
        d = self.world.grid(self.world.distance_m)
        return d[:, :, None] > d[:, None, :]

    def update(self) -> None:
        """Count the step the world has just taken."""
        w, t = self.world, self.t
        touching = w.contact.any(axis=2).reshape(-1)
        fouled = self._fouled
        if touching.any():
            _fouled(w.contact, w.contact_kind, w.distance_m, w.lateral, w.lateral_speed(), w.section,
                    w.track.straight, float(w.track.length_m), fouled)
        else:
            fouled[:] = False
        self.last_onset, self.last_new_fault = np.zeros(w.n, bool), np.zeros(w.n, bool)
        _count(t, self.quiet, self.fault_window, touching, fouled, self.last_contact, self.onset_step,
               self.episode_fault, self.last_foul, self.collisions, self.at_fault_collisions, self.last_onset,
               self.last_new_fault, self.off_course_s, self.wall_s, w.off_course_time, w.wall_time, self.prev_off,
               self.prev_wall)
        if self.last_onset.any():
            _onset_closing(self.last_onset, w.contact, self.prev_pos, self.prev_vel, self.onset_closing,
                           self.onset_other)
        self.last_fault_charge_s = np.zeros(w.n)
        for i in np.flatnonzero(self.last_new_fault):  # a few cars a race: the rule once, in FoulPrice.verdict
            self.last_fault_charge_s[i] = self.price.verdict(float(self.onset_closing[i]))[1]
        _count_passes(t, self.hold, w.distance_m, w.active, w.ghost, self.last_foul, self.settled, self.pass_start,
                      self.pass_fault, self.passes, self.clean_passes, self._held)
        self._remember()
        self.t += 1

    def per_car(self, cars: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The counts of the flat cars ``cars`` (indices; all by default)."""
        idx = np.arange(self.world.n) if cars is None else np.asarray(cars)
        return {name: getattr(self, name)[idx].copy() for name in self.FIELDS}


def standings(distance_m: np.ndarray, finish_time_s: np.ndarray) -> np.ndarray:
    """Places (1 = winner) of one race: finishers by finish time, then the rest by distance."""
    finished = np.isfinite(finish_time_s)
    key = np.where(finished, finish_time_s, 1e12 - distance_m)
    place = np.empty(len(key), np.int64)
    place[np.argsort(key, kind="stable")] = np.arange(1, len(key) + 1)
    return place


class LeaderClock:
    """The gap of every car of one race to its leader, step by step.

    The clock keeps the leading distance (the furthest any racing car has driven) against the race
    time, so it knows when the road's front first reached each distance. A car's gap at time ``t``
    and distance ``d`` is ``t`` less that time, interpolated between steps; a car behind where the
    leader started is as many seconds behind as the race is old. ``max_steps`` bounds the race.
    """

    def __init__(self, start_distance_m: np.ndarray, max_steps: int):
        self.lead_m = np.empty(max_steps + 1)
        self.time_s = np.empty(max_steps + 1)
        self.lead_m[0], self.time_s[0], self.n = float(np.max(start_distance_m)), 0.0, 1
        self.gap_s = np.zeros(len(start_distance_m))

    def update(self, time_s: float, distance_m: np.ndarray, racing: np.ndarray) -> np.ndarray:
        """The gaps at ``time_s`` with every car at ``distance_m``; only the ``racing`` cars move the
        leading distance and their own gap (the rest keep theirs). Returns a copy."""
        front = float(distance_m[racing].max()) if racing.any() else -np.inf
        k = self.n
        self.lead_m[k], self.time_s[k] = max(self.lead_m[k - 1], front), time_s
        self.n += 1
        lead, clock = self.lead_m[:self.n], self.time_s[:self.n]
        d = distance_m[racing]
        i = np.searchsorted(lead, d, side="left")  # the first step at which the front was at d or beyond
        first = i == 0
        i = np.maximum(i, 1)
        span = lead[i] - lead[i - 1]  # > 0: lead[i - 1] < d <= lead[i]
        frac = np.where(span > 0, (d - lead[i - 1]) / np.where(span > 0, span, 1.0), 1.0)
        passed_at = np.where(first, clock[0], clock[i - 1] + frac * (clock[i] - clock[i - 1]))
        self.gap_s[racing] = time_s - passed_at
        return self.gap_s.copy()
