"""The batched multi-car world: ``[worlds, cars]`` of one car class on one track.

``World.step(actions)`` advances one agent step (0.1 s) as 6 physics frames of 1/60 s: the
dynamics, the track, walls, surfaces, car-car contacts and slipstream of
:mod:`sophy.sim.kernel`, the simulator's one physics. The world then times the laps.

Per-car state is stored flat (``worlds * cars``) and exposed as ``[worlds, cars]`` views by
:meth:`World.grid`. Per-pair contact state is ``[worlds, cars, cars]``:

- ``contact[w, i, j]``: cars i and j touched during the last step (symmetric);
- ``contact_kind[w, i, j]``: which part of car i touched car j (``CONTACT_FRONT``,
  ``CONTACT_REAR``, ``CONTACT_SIDE``; 0 when no contact). A rear-end of i into j shows as
  ``kind[i, j] == FRONT`` and ``kind[j, i] == REAR``.
"""

from __future__ import annotations

import numpy as np

from sophy.sim import kernel
from sophy.sim.car import CarParams
from sophy.sim.dynamics import rotate
from sophy.sim.kernel import (  # noqa: F401  (the clock, the contact parts and the slipstream's cap are the world's API)
    CONTACT_FRONT, CONTACT_NONE, CONTACT_REAR, CONTACT_SIDE, FRAME_DT, FRAMES_PER_STEP, SLIP_MAX_CUT, STEP_DT,
)
from sophy.sim.track import Track


class World:
    """Batched race worlds. All arrays are allocated once and written in place."""

    def __init__(self, track: Track, car: CarParams, n_worlds: int = 1, n_cars: int = 1):
        if not 1 <= n_cars <= 20:
            raise ValueError(f"n_cars must be in 1..20 (the game's limit), got {n_cars}")
        if n_worlds < 1:
            raise ValueError(f"n_worlds must be >= 1, got {n_worlds}")
        self.track = track
        self.car = car
        self.consts = kernel.car_consts(car)  # the car class's constants, by name
        self.n_worlds, self.n_cars = n_worlds, n_cars
        n = n_worlds * n_cars
        self.n = n
        #: The cars' state and their place on the track, by name: the kernels' arrays (never
        #: replaced, written in place). All but the state proper are the world's attributes too.
        self.state = self.arrays = kernel.car_arrays(n)
        for name in kernel.CarArrays._fields[len(kernel.STATE_FIELDS):]:
            setattr(self, name, getattr(self.arrays, name))
        #: Worlds whose cars pass through each other (time-trial ghosts): no contacts, no slipstream.
        self.ghost = np.zeros(n_worlds, bool)
        self.next_line_m = np.zeros(n)
        self.lap_start_time = np.full(n, np.nan)
        self.laps_completed = np.zeros(n, np.int64)
        self.last_lap_time = np.full(n, np.nan)
        self.best_lap_time = np.full(n, np.nan)  # best valid lap
        self.lap_completed = np.zeros(n, bool)  # a lap ended during the last step
        self.lap_valid = np.zeros(n, bool)  # validity of the lap that ended
        self.contact = np.zeros((n_worlds, n_cars, n_cars), bool)
        self.contact_kind = np.zeros((n_worlds, n_cars, n_cars), np.int8)
        self.time_s = 0.0
        self.steps = 0
        self.energy_gaining_contacts = 0
        self.pair_mask = ~np.eye(n_cars, dtype=bool)  # [i, j]: two different cars
        self.last_actions = np.zeros((n, 2))
        self._k_track = kernel.track_arrays(track, bool(np.any(track.bank != 0.0)))
        self._k_pairs = kernel.pair_arrays(n_worlds, n_cars, self.contact, self.contact_kind, self.ghost)
        self._no_hold = np.zeros(n, np.int64)

    # ------------------------------------------------------------------ views
    def grid(self, flat: np.ndarray) -> np.ndarray:
        """``[worlds * cars, ...]`` → ``[worlds, cars, ...]`` view."""
        return flat.reshape(self.n_worlds, self.n_cars, *flat.shape[1:])

    def speed(self) -> np.ndarray:
        return np.hypot(self.state.vx, self.state.vy)

    # ------------------------------------------------------------------ resets
    def reset(
        self,
        mask: np.ndarray,
        s: np.ndarray,
        lateral: np.ndarray | float = 0.0,
        speed: np.ndarray | float = 0.0,
        heading_offset: np.ndarray | float = 0.0,
    ) -> None:
        """Place the cars selected by ``mask[worlds, cars]`` at launch specs (same shape or scalar).

        Launch specs are arc length ``s`` (m), lateral offset (m, + left), speed (m/s) and heading
        relative to the centre line (rad). Unselected cars are untouched.
        """
        sel = np.asarray(mask, bool).reshape(-1)
        if not sel.any():
            return
        shape = (self.n_worlds, self.n_cars)
        pick = lambda v: np.broadcast_to(np.asarray(v, np.float64), shape).reshape(-1)[sel]  # noqa: E731
        s_sel = self.track.wrap(pick(s))
        n_sel, v_sel, h_sel = pick(lateral), pick(speed), pick(heading_offset)
        x, y = self.track.position(s_sel, n_sel)
        st = self.state
        st.x[sel], st.y[sel] = x, y
        st.yaw[sel] = self.track.interp_heading(s_sel) + h_sel
        st.vx[sel] = np.maximum(v_sel, 0.0)
        for arr in (st.vy, st.yaw_rate, st.steer, st.ax, st.ay, st.throttle, st.brake, st.slip_angle, st.slip_ratio,
                    self.lap_off_course_time, self.off_course_time, self.wall_time, self.last_actions,
                    self.step_yaw_rate):
            arr[sel] = 0.0
        self.active[sel] = True
        self.track_index[sel] = np.round(s_sel / self.track.ds_m).astype(np.int64) % self.track.n_points
        self.s[sel] = s_sel
        self.distance_m[sel] = s_sel
        L = self.track.length_m
        # The first line crossing starts the first timed lap.
        self.next_line_m[sel] = np.floor(s_sel / L) * L + L
        self.lap_start_time[sel] = np.nan
        self.laps_completed[sel] = 0
        self.last_lap_time[sel] = np.nan
        self.best_lap_time[sel] = np.nan
        self.lap_completed[sel] = False
        kernel.place(self.arrays, self._k_track, self.consts, np.flatnonzero(sel))
        st.tyre_load[sel] = self.consts.nominal_load  # a first estimate before the first frame
        cm = self.grid(sel)
        self.contact[cm] = False
        self.contact_kind[cm] = 0

    def deactivate(self, mask: np.ndarray) -> None:
        """Remove cars from the race: they stop and take no part in contacts or slipstream."""
        sel = np.asarray(mask, bool).reshape(-1)
        self.active[sel] = False
        for arr in (self.state.vx, self.state.vy, self.state.yaw_rate, self.step_yaw_rate):
            arr[sel] = 0.0

    # ------------------------------------------------------------------ step
    def step(
        self,
        actions: np.ndarray,
        held_actions: np.ndarray | None = None,
        hold_frames: np.ndarray | None = None,
    ) -> None:
        """Advance 0.1 s. ``actions[worlds, cars, 2]`` = (steering, throttle/brake) in [-1, 1].

        For input delays: car k drives ``held_actions`` for its first ``hold_frames[k]`` frames of
        the step (0..6) and ``actions`` for the rest.
        """
        a = self._clean(actions)
        if held_actions is not None and hold_frames is not None:
            held = self._clean(held_actions)
            hold = np.asarray(hold_frames).reshape(self.n)
        else:
            held, hold = a, None
        self.last_actions[:] = a if hold is None else np.where((hold >= FRAMES_PER_STEP)[:, None], held, a)
        s_before = self.s.copy()
        yaw_before = self.state.yaw.copy()
        self.contact[:] = False
        self.contact_kind[:] = 0
        self.wall_contact[:] = False
        self.lap_completed[:] = False
        hold = self._no_hold if hold is None else np.ascontiguousarray(hold, np.int64)
        self.energy_gaining_contacts += kernel.step_frames(
            self.arrays, self._k_track, self.consts, self._k_pairs, self.n_cars, np.ascontiguousarray(a),
            np.ascontiguousarray(held), hold)
        self._laps(s_before)
        # The yaw rate over the step (its mean, not the last frame's): the built-in AI damps its
        # steering on it (sim/ai/steering.py says why).
        self.step_yaw_rate[:] = ((self.state.yaw - yaw_before + np.pi) % (2 * np.pi) - np.pi) / STEP_DT
        self.time_s += STEP_DT
        self.steps += 1

    def _clean(self, actions: np.ndarray) -> np.ndarray:
        a = np.asarray(actions, np.float64).reshape(self.n, 2)
        if not np.all(np.isfinite(a)):
            raise ValueError("actions contain NaN or inf")
        a = np.clip(a, -1.0, 1.0)
        a[~self.active] = (0.0, -1.0)
        return a

    def lateral_speed(self) -> np.ndarray:
        """Each car's speed across the track (m/s, + towards the left edge)."""
        rel = self.state.yaw - self.track_heading
        return rotate(self.state.vx, self.state.vy, np.cos(rel), np.sin(rel))[1]

    # ------------------------------------------------------------------ laps
    def _laps(self, s_before: np.ndarray) -> None:
        L = self.track.length_m
        ds = self.track.along_gap(self.s, s_before)
        old = self.distance_m.copy()
        self.distance_m += ds * self.active
        crossed = (self.distance_m >= self.next_line_m) & self.active
        if not crossed.any():
            return
        k = np.flatnonzero(crossed)
        span = np.maximum(self.distance_m[k] - old[k], 1e-9)
        frac = np.clip((self.next_line_m[k] - old[k]) / span, 0.0, 1.0)
        t_cross = self.time_s + frac * STEP_DT
        timed = np.isfinite(self.lap_start_time[k])
        lap = t_cross - self.lap_start_time[k]
        valid = timed & (self.lap_off_course_time[k] <= 0.0)
        kt = k[timed]
        self.last_lap_time[kt] = lap[timed]
        self.laps_completed[kt] += 1
        self.lap_completed[kt] = True
        self.lap_valid[k] = valid
        kv = k[valid]
        best = self.best_lap_time[kv]
        self.best_lap_time[kv] = np.where(np.isnan(best), lap[valid], np.minimum(best, lap[valid]))
        self.lap_start_time[k] = t_cross
        self.lap_off_course_time[k] = 0.0
        self.next_line_m[k] += L
