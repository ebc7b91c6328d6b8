"""The batched multi-car world: ``[worlds, cars]`` of one car class on one track.

``World.step(actions)`` advances one agent step (0.1 s) as 6 physics frames of 1/60 s. Each frame
integrates the dynamics, projects every car onto the track, applies walls and the off-course
surface, and resolves car-car contacts. Once per step it computes slipstream and lap timing.

Per-car state is stored flat (``worlds * cars``) and exposed as ``[worlds, cars]`` views by
:meth:`World.grid`. Per-pair contact state is ``[worlds, cars, cars]``:

- ``contact[w, i, j]``: cars i and j touched during the last step (symmetric);
- ``contact_kind[w, i, j]``: which part of car i touched car j (``CONTACT_FRONT``,
  ``CONTACT_REAR``, ``CONTACT_SIDE``; 0 when no contact). A rear-end of i into j shows as
  ``kind[i, j] == FRONT`` and ``kind[j, i] == REAR``.
"""

from __future__ import annotations

import numpy as np

from sophy.sim.car import CarParams
from sophy.sim.dynamics import FRAME_DT, CarState, Dynamics
from sophy.sim.track import Track

FRAMES_PER_STEP = 6
STEP_DT = FRAMES_PER_STEP * FRAME_DT  # 0.1 s

CONTACT_NONE, CONTACT_FRONT, CONTACT_REAR, CONTACT_SIDE = 0, 1, 2, 3

# Slipstream: the drag cut is full up to SLIP_NEAR_M behind a car, fading to 0 at SLIP_RANGE_M,
# inside a cone that widens behind the leader; it scales with the leader's speed.
SLIP_MAX_CUT = 0.35
SLIP_NEAR_M = 8.0
SLIP_RANGE_M = 35.0
SLIP_CONE_DEG = 6.0
SLIP_FULL_SPEED_MPS = 40.0

CONTACT_RESTITUTION = 0.2
CONTACT_MAX_ALONG_M = 40.0  # cars further apart than this along the centre line never touch
CONTACT_FRICTION = 0.3
WALL_RESTITUTION = 0.1
WALL_FRICTION = 0.4
WALL_SCRUB_PER_FRAME = 0.02


class World:
    """Batched race worlds. All arrays are allocated once and written in place."""

    def __init__(self, track: Track, car: CarParams, n_worlds: int = 1, n_cars: int = 1, seed: int = 0):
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
        self._laps(s_before)
        self.time_s += STEP_DT
        self.steps += 1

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
        self._rel_cos = np.cos(rel)
        self._rel_sin = np.sin(rel)

    def lateral_speed(self) -> np.ndarray:
        """Each car's speed across the track (m/s, + towards the left edge)."""
        rel = self.state.yaw - self.track_heading
        return self.state.vx * np.sin(rel) + self.state.vy * np.cos(rel)

    def tyre_lateral(self) -> np.ndarray:
        """Lateral offset of each tyre's contact patch [n, 4] (m, + left)."""
        c, s = self._rel_cos, self._rel_sin
        d = self.dyn
        return self.lateral[:, None] + d.wheel_x * s[:, None] + d.wheel_y * c[:, None]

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

    def _walls(self) -> None:
        st = self.state
        extent = self._half_wid * np.abs(self._rel_cos) + self._half_len * np.abs(self._rel_sin)
        idx = self.track_index
        pen_left = self.lateral + extent - self.track.wall_left[idx]
        pen_right = -self.lateral + extent - self.track.wall_right[idx]
        hit = ((pen_left > 0) | (pen_right > 0)) & self.active
        self.wall_contact_frame = hit
        if not hit.any():
            return
        self.wall_contact |= hit
        k = np.flatnonzero(hit)
        side = np.where(pen_left[k] > 0, 1.0, -1.0)  # +1: left wall
        push = -side * np.maximum(np.where(side > 0, pen_left[k], pen_right[k]), 0.0)
        nx = -np.sin(self.track_heading[k])  # left normal of the centre line
        ny = np.cos(self.track_heading[k])
        st.x[k] += push * nx
        st.y[k] += push * ny
        self.lateral[k] += push
        # World velocity; remove the component into the wall, then scrub the tangential part.
        cy, sy = np.cos(st.yaw[k]), np.sin(st.yaw[k])
        vwx = st.vx[k] * cy - st.vy[k] * sy
        vwy = st.vx[k] * sy + st.vy[k] * cy
        vn = (vwx * nx + vwy * ny) * side  # > 0: moving into the wall
        into = np.maximum(vn, 0.0)
        vwx -= side * (1 + WALL_RESTITUTION) * into * nx
        vwy -= side * (1 + WALL_RESTITUTION) * into * ny
        tx, ty = ny, -nx
        vt = vwx * tx + vwy * ty
        vt_new = np.sign(vt) * np.maximum(np.abs(vt) * (1 - WALL_SCRUB_PER_FRAME) - WALL_FRICTION * into, 0.0)
        vwx += (vt_new - vt) * tx
        vwy += (vt_new - vt) * ty
        st.vx[k] = np.maximum(vwx * cy + vwy * sy, 0.0)
        st.vy[k] = -vwx * sy + vwy * cy
        st.yaw_rate[k] *= 0.7

    # ------------------------------------------------------------------ cars
    def _contact_candidates(self) -> None:
        """Pairs that may touch during the coming step: the broad phase, once per step.

        A pair is a candidate when its distance is below the contact radius plus the distance the
        two cars can close in one step (their speeds, with a 50 % and 1 m margin for impulses).
        """
        st = self.state
        x, y = self.grid(st.x), self.grid(st.y)
        dx = x[:, None, :] - x[:, :, None]  # [w, i, j] = x_j - x_i
        dy = y[:, None, :] - y[:, :, None]
        v = self.grid(st.speed())
        reach = np.sqrt(self._broad_r2) + 1.5 * STEP_DT * (v[:, :, None] + v[:, None, :]) + 1.0
        act = self.grid(self.active)
        near = (dx * dx + dy * dy < reach * reach) & self._upper & act[:, :, None] & act[:, None, :]
        near &= ~self.ghost[:, None, None]
        # Cars far apart along the lap are on different levels of a crossover (a bridge over the
        # track), however close in x, y.
        L = self.track.length_m
        s = self.grid(self.s)
        along = np.abs(np.mod(s[:, None, :] - s[:, :, None] + L / 2, L) - L / 2)
        near &= along < CONTACT_MAX_ALONG_M
        self._candidates = np.nonzero(near)

    def _contacts(self) -> None:
        """Oriented-rectangle contacts: separate every overlap, exchange an impulse."""
        if self.n_cars < 2:
            return
        st = self.state
        w, i, j = self._candidates
        if w.size == 0:
            return
        gi = w * self.n_cars + i
        gj = w * self.n_cars + j
        dxk, dyk = st.x[gj] - st.x[gi], st.y[gj] - st.y[gi]
        near = dxk * dxk + dyk * dyk < self._broad_r2
        if not near.any():
            return
        w, i, j, gi, gj, dxk, dyk = w[near], i[near], j[near], gi[near], gj[near], dxk[near], dyk[near]
        yi, yj = st.yaw[gi], st.yaw[gj]
        axes = np.stack(
            [
                np.stack([np.cos(yi), np.sin(yi)], 1),
                np.stack([-np.sin(yi), np.cos(yi)], 1),
                np.stack([np.cos(yj), np.sin(yj)], 1),
                np.stack([-np.sin(yj), np.cos(yj)], 1),
            ],
            1,
        )  # [k, 4 axes, 2]
        hl, hw = self._half_len, self._half_wid

        def radius(yaw: np.ndarray) -> np.ndarray:
            u = np.stack([np.cos(yaw), np.sin(yaw)], 1)[:, None, :]
            v = np.stack([-np.sin(yaw), np.cos(yaw)], 1)[:, None, :]
            return hl * np.abs((axes * u).sum(-1)) + hw * np.abs((axes * v).sum(-1))

        dist = np.abs(axes[..., 0] * dxk[:, None] + axes[..., 1] * dyk[:, None])
        overlap = radius(yi) + radius(yj) - dist  # [k, 4]
        hit = np.all(overlap > 0, axis=1)
        if not hit.any():
            return
        w, i, j, gi, gj = w[hit], i[hit], j[hit], gi[hit], gj[hit]
        overlap, axes = overlap[hit], axes[hit]
        dxk, dyk = dxk[hit], dyk[hit]
        best = np.argmin(overlap, axis=1)
        k = np.arange(len(best))
        depth = overlap[k, best]
        nrm = axes[k, best]
        flip = np.where(nrm[:, 0] * dxk + nrm[:, 1] * dyk < 0, -1.0, 1.0)
        nx, ny = nrm[:, 0] * flip, nrm[:, 1] * flip  # from i to j
        # Position correction: move each car half the depth (plus a small slop) apart.
        corr = 0.5 * depth + 0.01
        np.add.at(st.x, gi, -corr * nx)
        np.add.at(st.y, gi, -corr * ny)
        np.add.at(st.x, gj, corr * nx)
        np.add.at(st.y, gj, corr * ny)
        # Impulses, one contact after another (a car may touch several others in one frame).
        ci, si = np.cos(st.yaw[gi]), np.sin(st.yaw[gi])
        cj, sj = np.cos(st.yaw[gj]), np.sin(st.yaw[gj])
        self._impulses(gi, gj, nx, ny, dxk / 2, dyk / 2)
        # Contact flags and the geometry seen from each car.
        self.contact[w, i, j] = True
        self.contact[w, j, i] = True
        self.contact_kind[w, i, j] = _kind(nx * ci + ny * si, -nx * si + ny * ci)
        self.contact_kind[w, j, i] = _kind(-(nx * cj + ny * sj), -(-nx * sj + ny * cj))

    def _impulses(self, gi: np.ndarray, gj: np.ndarray, nx: np.ndarray, ny: np.ndarray,
                  rx: np.ndarray, ry: np.ndarray) -> None:
        """Rigid-body contact impulses between the car pairs (gi, gj), applied in turn.

        ``n`` is the contact normal from i to j and the contact point sits at ``+r`` from i's
        centre (``-r`` from j's). Each pair takes a normal impulse that leaves its closing speed
        at the point times ``-CONTACT_RESTITUTION``, then a friction impulse that at most stops
        the sliding there, capped at ``CONTACT_FRICTION`` times the normal one. Each impulse
        uses the current velocities and the pair's effective mass (mass and yaw inertia), so
        momentum is conserved and no impulse adds kinetic energy. The velocities go back to
        the body frame with the forward speed floored at 0, which only removes energy.
        """
        st = self.state
        touched = np.unique(np.concatenate([gi, gj]))
        slot = {int(c): k for k, c in enumerate(touched)}
        cy, sy = np.cos(st.yaw[touched]), np.sin(st.yaw[touched])
        vx = (st.vx[touched] * cy - st.vy[touched] * sy).tolist()  # world frame, per touched car
        vy = (st.vx[touched] * sy + st.vy[touched] * cy).tolist()
        om = st.yaw_rate[touched].tolist()
        inv_m = 1.0 / self.dyn.m
        inv_i = 1.0 / self.car.yaw_inertia_kgm2
        e, mu = CONTACT_RESTITUTION, CONTACT_FRICTION
        for a, b, n_x, n_y, r_x, r_y in zip(gi.tolist(), gj.tolist(), nx.tolist(), ny.tolist(), rx.tolist(), ry.tolist()):
            a, b = slot[a], slot[b]
            t_x, t_y = -n_y, n_x
            normal = 0.0
            for d_x, d_y, restitution in ((n_x, n_y, e), (t_x, t_y, None)):
                # relative velocity of j's point against i's along d (i's point at +r, j's at -r)
                rel = (vx[b] + om[b] * r_y - vx[a] + om[a] * r_y) * d_x + (vy[b] - om[b] * r_x - vy[a] - om[a] * r_x) * d_y
                arm = r_x * d_y - r_y * d_x  # r x d (j's arm is -r x d)
                k = 2.0 * inv_m + 2.0 * arm * arm * inv_i
                if restitution is not None:
                    if rel >= 0.0:
                        break  # parting already: no impulse, no friction
                    lam = -(1.0 + restitution) * rel / k
                    normal = lam
                else:
                    lam = min(max(-rel / k, -mu * normal), mu * normal)
                vx[b] += lam * d_x * inv_m
                vy[b] += lam * d_y * inv_m
                om[b] -= lam * arm * inv_i
                vx[a] -= lam * d_x * inv_m
                vy[a] -= lam * d_y * inv_m
                om[a] -= lam * arm * inv_i
        vwx, vwy = np.array(vx), np.array(vy)
        before = self.kinetic_energy(touched).sum()
        st.vx[touched] = np.maximum(vwx * cy + vwy * sy, 0.0)
        st.vy[touched] = -vwx * sy + vwy * cy
        st.yaw_rate[touched] = np.array(om)
        # An audit kept for the fuzz checks: contact resolutions that raised the energy.
        self.energy_gaining_contacts += int(self.kinetic_energy(touched).sum() > before * (1 + 1e-9) + 1e-6)

    def kinetic_energy(self, cars: np.ndarray | None = None) -> np.ndarray:
        """Translational plus yaw kinetic energy of each car (J)."""
        st = self.state
        sel = slice(None) if cars is None else cars
        return 0.5 * self.dyn.m * (st.vx[sel] ** 2 + st.vy[sel] ** 2) + 0.5 * self.car.yaw_inertia_kgm2 * st.yaw_rate[sel] ** 2

    def _slipstream(self) -> None:
        if self.n_cars < 2:
            self.slipstream[:] = 0.0
            return
        st = self.state
        x, y, yaw = self.grid(st.x), self.grid(st.y), self.grid(st.yaw)
        dx = x[:, :, None] - x[:, None, :]  # [w, i, j] = x_i - x_j (follower i, leader j)
        dy = y[:, :, None] - y[:, None, :]
        c, s = np.cos(yaw)[:, None, :], np.sin(yaw)[:, None, :]
        along = dx * c + dy * s  # i's position along j's heading
        side = -dx * s + dy * c
        behind = -along - self.car.length_m
        cone = self._half_wid + 0.5 + np.maximum(behind, 0.0) * np.tan(np.deg2rad(SLIP_CONE_DEG))
        depth = np.clip((SLIP_RANGE_M - behind) / (SLIP_RANGE_M - SLIP_NEAR_M), 0.0, 1.0)
        width = np.clip(1.0 - np.abs(side) / cone, 0.0, 1.0)
        lead_speed = self.grid(self.state.speed())[:, None, :]
        fast = np.clip(lead_speed / SLIP_FULL_SPEED_MPS, 0.0, 1.0) ** 2
        act = self.grid(self.active)
        valid = (behind > -self.car.length_m * 0.5) & act[:, :, None] & act[:, None, :] & self._pair_mask
        valid &= ~self.ghost[:, None, None]
        # Only a car ahead on the same stretch of track: not one on a bridge above it.
        s_trk = self.grid(self.s)
        L = self.track.length_m
        valid &= np.abs(np.mod(s_trk[:, :, None] - s_trk[:, None, :] + L / 2, L) - L / 2) < CONTACT_MAX_ALONG_M + SLIP_RANGE_M
        cut = np.where(valid, SLIP_MAX_CUT * depth * width * fast, 0.0).sum(axis=2)
        self.slipstream[:] = np.minimum(cut, SLIP_MAX_CUT).reshape(-1)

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


def _kind(bx: np.ndarray, by: np.ndarray) -> np.ndarray:
    """Contact part from the contact normal in the car's body frame (x forward)."""
    return np.where(
        np.abs(bx) >= np.abs(by),
        np.where(bx > 0, CONTACT_FRONT, CONTACT_REAR),
        CONTACT_SIDE,
    ).astype(np.int8)
