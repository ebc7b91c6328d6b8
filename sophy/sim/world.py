"""The batched multi-car world: ``[worlds, cars]`` of one car class on one track.

``World.step(actions)`` advances one agent step (0.1 s) as 6 physics frames of 1/60 s. Each frame
integrates the dynamics, projects every car onto the track, applies walls (``walls.py``) and the
off-course surface, and resolves car-car contacts (``contacts.py``). Once per step it computes
slipstream (``slipstream.py``) and lap timing.

Per-car state is stored flat (``worlds * cars``) and exposed as ``[worlds, cars]`` views by
:meth:`World.grid`. Per-pair contact state is ``[worlds, cars, cars]``:

- ``contact[w, i, j]``: cars i and j touched during the last step (symmetric);
- ``contact_kind[w, i, j]``: which part of car i touched car j (``CONTACT_FRONT``,
  ``CONTACT_REAR``, ``CONTACT_SIDE``; 0 when no contact). A rear-end of i into j shows as
  ``kind[i, j] == FRONT`` and ``kind[j, i] == REAR``.
"""

from __future__ import annotations

import os

import numpy as np

from sophy.core.errors import SophyInputError
from sophy.sim.car import CarParams
from sophy.sim.contacts import (  # noqa: F401  (the contact parts are part of the world's API)
    CONTACT_FRICTION, CONTACT_FRONT, CONTACT_MAX_ALONG_M, CONTACT_NONE, CONTACT_REAR, CONTACT_RESTITUTION,
    CONTACT_SIDE, ContactsMixin,
)
from sophy.sim.dynamics import FRAME_DT, FRAMES_PER_STEP, STEP_DT, CarState, Dynamics, rotate  # noqa: F401
from sophy.sim.slipstream import SLIP_MAX_CUT, SlipstreamMixin  # noqa: F401
from sophy.sim.track import Track
from sophy.sim.walls import WallsMixin

#: ``numba``: the compiled frame loop of ``kernel.py`` (the default); ``numpy``: the reference path.
BACKENDS = ("numba", "numpy")
#: Environment variable that picks the backend of worlds built without one (``numba`` if unset).
BACKEND_ENV = "SOPHY_SIM_BACKEND"


def default_backend() -> str:
    """The backend named by ``$SOPHY_SIM_BACKEND``, else ``numba``."""
    name = os.environ.get(BACKEND_ENV, "") or "numba"
    if name not in BACKENDS:
        raise SophyInputError(f"{BACKEND_ENV}={name!r}: expected one of {', '.join(BACKENDS)}")
    return name




class World(WallsMixin, ContactsMixin, SlipstreamMixin):
    """Batched race worlds. All arrays are allocated once and written in place."""

    def __init__(self, track: Track, car: CarParams, n_worlds: int = 1, n_cars: int = 1, seed: int = 0,
                 backend: str | None = None):
        backend = default_backend() if backend is None else backend
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        if not 1 <= n_cars <= 20:
            raise ValueError(f"n_cars must be in 1..20 (the game's limit), got {n_cars}")
        if n_worlds < 1:
            raise ValueError(f"n_worlds must be >= 1, got {n_worlds}")
        self.track = track
        self.car = car
        self.dyn = Dynamics(car)
        self.n_worlds, self.n_cars = n_worlds, n_cars
        n = n_worlds * n_cars
        self.n = n
        self.rng = np.random.default_rng(seed)
        self.state = CarState.zeros(n)
        self.active = np.zeros(n, bool)
        #: Worlds whose cars pass through each other (time-trial ghosts): no contacts, no slipstream.
        self.ghost = np.zeros(n_worlds, bool)
        # Track-relative state
        self.s = np.zeros(n)
        self.lateral = np.zeros(n)
        self.track_heading = np.zeros(n)
        self.track_index = np.zeros(n, np.int64)
        self.section = np.zeros(n, np.int64)
        self.distance_m = np.zeros(n)  # unwrapped progress along the centre line
        self.tyre_out = np.zeros((n, 4), bool)
        self.surface_grip = np.ones((n, 4))
        self.off_course = np.zeros(n, bool)
        self.off_course_time = np.zeros(n)
        self.wall_contact = np.zeros(n, bool)
        self.wall_contact_frame = np.zeros(n, bool)
        self.wall_time = np.zeros(n)
        self.slipstream = np.zeros(n)
        # Laps
        self.next_line_m = np.zeros(n)
        self.lap_start_time = np.full(n, np.nan)
        self.laps_completed = np.zeros(n, np.int64)
        self.last_lap_time = np.full(n, np.nan)
        self.best_lap_time = np.full(n, np.nan)  # best valid lap
        self.lap_off_course_time = np.zeros(n)
        self.lap_completed = np.zeros(n, bool)  # a lap ended during the last step
        self.lap_valid = np.zeros(n, bool)  # validity of the lap that ended
        # Pairs
        self.contact = np.zeros((n_worlds, n_cars, n_cars), bool)
        self.contact_kind = np.zeros((n_worlds, n_cars, n_cars), np.int8)
        self.time_s = 0.0
        self.steps = 0
        self.energy_gaining_contacts = 0
        self._car_index = np.arange(n)
        self._world_of = np.repeat(np.arange(n_worlds), n_cars)
        self._pair_mask = ~np.eye(n_cars, dtype=bool)
        self._upper = np.triu(np.ones((n_cars, n_cars), bool), 1)
        self._half_len = car.length_m / 2
        self._half_wid = car.width_m / 2
        self._broad_r2 = (car.length_m**2 + car.width_m**2) * 1.05
        self.last_actions = np.zeros((n, 2))
        self._banked = bool(np.any(track.bank != 0.0))
        self._rel_cos = np.ones(n)
        self._rel_sin = np.zeros(n)
        self.backend = backend
        if backend == "numba":
            self._init_kernel()

    def _init_kernel(self) -> None:
        """The compiled path's views: named tuples over the world's own arrays (never replaced)."""
        from sophy.sim import kernel

        st = self.state
        self._k_cars = kernel.CarArrays(
            st.x, st.y, st.yaw, st.vx, st.vy, st.yaw_rate, st.steer, st.ax, st.ay, st.tyre_load, st.slip_angle,
            st.slip_ratio, st.throttle, st.brake, self.active, self.s, self.lateral, self.track_heading,
            self.track_index, self.section, self.tyre_out, self.surface_grip, self.off_course, self.off_course_time,
            self.lap_off_course_time, self.wall_contact, self.wall_contact_frame, self.wall_time, self._rel_cos,
            self._rel_sin, self.slipstream,
        )
        self._k_track = kernel.track_arrays(self.track, self._banked)
        self._k_car = kernel.car_consts(self.dyn, self.car.length_m, self.car.width_m)
        self._k_pairs = kernel.pair_arrays(self.n_worlds, self.n_cars, self.contact, self.contact_kind, self.ghost)
        self._no_hold = np.zeros(self.n, np.int64)
        self._step_frames = kernel.step_frames

    # ------------------------------------------------------------------ views
    def grid(self, flat: np.ndarray) -> np.ndarray:
        """``[worlds * cars, ...]`` → ``[worlds, cars, ...]`` view."""
        return flat.reshape(self.n_worlds, self.n_cars, *flat.shape[1:])

    def speed(self) -> np.ndarray:
        return self.state.speed()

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
        for arr in (st.vy, st.yaw_rate, st.steer, st.ax, st.ay, st.throttle, st.brake):
            arr[sel] = 0.0
        st.slip_angle[sel] = 0.0
        st.slip_ratio[sel] = 0.0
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
        self.lap_off_course_time[sel] = 0.0
        self.off_course_time[sel] = 0.0
        self.wall_time[sel] = 0.0
        self.lap_completed[sel] = False
        self.last_actions[sel] = 0.0
        self._project(sel)
        st.tyre_load[sel] = self.dyn.nominal_load  # a first estimate before the first frame
        cm = self.grid(sel)
        self.contact[cm] = False
        self.contact_kind[cm] = 0

    def deactivate(self, mask: np.ndarray) -> None:
        """Remove cars from the race: they stop and take no part in contacts or slipstream."""
        sel = np.asarray(mask, bool).reshape(-1)
        self.active[sel] = False
        self.state.vx[sel] = 0.0
        self.state.vy[sel] = 0.0
        self.state.yaw_rate[sel] = 0.0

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
        self.contact[:] = False
        self.contact_kind[:] = 0
        self.wall_contact[:] = False
        self.lap_completed[:] = False
        if self.backend == "numba":
            self._step_kernel(a, held, hold)
        else:
            self._step_numpy(a, held, hold)
        self._laps(s_before)
        self.time_s += STEP_DT
        self.steps += 1

    def _step_kernel(self, a: np.ndarray, held: np.ndarray, hold: np.ndarray | None) -> None:
        hold = self._no_hold if hold is None else np.ascontiguousarray(hold, np.int64)
        self.energy_gaining_contacts += self._step_frames(
            self._k_cars, self._k_track, self._k_car, self._k_pairs, self.n_cars, np.ascontiguousarray(a),
            np.ascontiguousarray(held), hold)

    def _step_numpy(self, a: np.ndarray, held: np.ndarray, hold: np.ndarray | None) -> None:
        """The reference path: the same frames as whole-array numpy calls."""
        self._slipstream()
        if self.n_cars > 1:
            self._contact_candidates()
        drag_scale = 1.0 - self.slipstream
        steer, pedal = a[:, 0], a[:, 1]
        for frame in range(FRAMES_PER_STEP):
            if hold is not None:
                frame_a = np.where((frame < hold)[:, None], held, a)
                steer, pedal = frame_a[:, 0], frame_a[:, 1]
            slope = self.track.slope[self.track_index] * self._rel_cos
            bank = self.track.bank[self.track_index] * self._rel_cos if self._banked else None
            self.dyn.integrate_frame(
                self.state, steer, pedal, self.surface_grip, drag_scale, slope,
                report_slip_ratio=frame == FRAMES_PER_STEP - 1, bank=bank,
            )
            self._park_inactive()
            self._project()
            self._relative_heading()
            self._walls()
            self._contacts()
            self._surface()
            self.off_course_time += self.off_course * FRAME_DT
            self.lap_off_course_time += self.off_course * FRAME_DT
            self.wall_time += self.wall_contact_frame * FRAME_DT

    def _clean(self, actions: np.ndarray) -> np.ndarray:
        a = np.asarray(actions, np.float64).reshape(self.n, 2)
        if not np.all(np.isfinite(a)):
            raise ValueError("actions contain NaN or inf")
        a = np.clip(a, -1.0, 1.0)
        a[~self.active] = (0.0, -1.0)
        return a

    def _park_inactive(self) -> None:
        idle = ~self.active
        if idle.any():
            st = self.state
            st.vx[idle] = 0.0
            st.vy[idle] = 0.0
            st.yaw_rate[idle] = 0.0

    # ------------------------------------------------------------------ track
    def _project(self, sel: np.ndarray | None = None) -> None:
        st = self.state
        if sel is None:
            xy = np.stack([st.x, st.y], axis=1)
            p = self.track.project(xy, self.track_index)
            self.s[:], self.lateral[:], self.track_heading[:] = p.s, p.n, p.heading
            self.track_index[:], self.section[:] = p.index, p.section
        else:
            xy = np.stack([st.x[sel], st.y[sel]], axis=1)
            p = self.track.project(xy, self.track_index[sel])
            self.s[sel], self.lateral[sel], self.track_heading[sel] = p.s, p.n, p.heading
            self.track_index[sel], self.section[sel] = p.index, p.section
            self._relative_heading()
            self._surface(sel)

    def _relative_heading(self) -> None:
        """Cosine and sine of the heading relative to the centre line, shared within a frame."""
        rel = self.state.yaw - self.track_heading
        np.cos(rel, out=self._rel_cos)
        np.sin(rel, out=self._rel_sin)

    def lateral_speed(self) -> np.ndarray:
        """Each car's speed across the track (m/s, + towards the left edge)."""
        rel = self.state.yaw - self.track_heading
        return rotate(self.state.vx, self.state.vy, np.cos(rel), np.sin(rel))[1]

    def tyre_lateral(self) -> np.ndarray:
        """Lateral offset of each tyre's contact patch [n, 4] (m, + left)."""
        c, s = self._rel_cos, self._rel_sin
        d = self.dyn
        return self.lateral[:, None] + rotate(d.wheel_x, d.wheel_y, c[:, None], s[:, None])[1]

    def _surface(self, sel: np.ndarray | None = None) -> None:
        tl = self.tyre_lateral()
        idx = self.track_index
        kerb = self.track.kerb_m
        out = (tl > (self.track.width_left[idx] + kerb)[:, None]) | (
            tl < -(self.track.width_right[idx] + kerb)[:, None]
        )
        if sel is None:
            self.tyre_out[:] = out
            self.off_course[:] = (out.sum(axis=1) >= 3) & self.active
            self.surface_grip[:] = np.where(out, self.track.grass_grip, 1.0)
        else:
            self.tyre_out[sel] = out[sel]
            self.off_course[sel] = out[sel].sum(axis=1) >= 3
            self.surface_grip[sel] = np.where(out[sel], self.track.grass_grip, 1.0)

    # ------------------------------------------------------------------ laps
    def _laps(self, s_before: np.ndarray) -> None:
        L = self.track.length_m
        ds = np.mod(self.s - s_before + L / 2, L) - L / 2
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
