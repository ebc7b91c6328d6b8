"""Car-car contacts: a broad phase once per step (pairs close in x, y *and* along the track, so
cars on a bridge and under it never touch), oriented-rectangle overlaps every frame, sequential
rigid-body impulses that conserve momentum and add no energy, and the contact part of each car."""

from __future__ import annotations

import numpy as np

from sophy.sim.dynamics import STEP_DT, rotate

CONTACT_NONE, CONTACT_FRONT, CONTACT_REAR, CONTACT_SIDE = 0, 1, 2, 3
CONTACT_RESTITUTION = 0.2
CONTACT_MAX_ALONG_M = 40.0  # cars further apart than this along the centre line never touch
CONTACT_FRICTION = 0.3


class ContactsMixin:
    """The contact phase of :class:`sophy.sim.world.World`'s frame (it holds the state)."""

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
        self.contact_kind[w, i, j] = _kind(*rotate(nx, ny, ci, -si))
        self.contact_kind[w, j, i] = _kind(*rotate(-nx, -ny, cj, -sj))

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
        vxw, vyw = rotate(st.vx[touched], st.vy[touched], cy, sy)  # world frame, per touched car
        vx, vy = vxw.tolist(), vyw.tolist()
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
        body_x, body_y = rotate(vwx, vwy, cy, -sy)
        st.vx[touched] = np.maximum(body_x, 0.0)
        st.vy[touched] = body_y
        st.yaw_rate[touched] = np.array(om)
        # An audit kept for the fuzz checks: contact resolutions that raised the energy.
        self.energy_gaining_contacts += int(self.kinetic_energy(touched).sum() > before * (1 + 1e-9) + 1e-6)

    def kinetic_energy(self, cars: np.ndarray | None = None) -> np.ndarray:
        """Translational plus yaw kinetic energy of each car (J)."""
        st = self.state
        sel = slice(None) if cars is None else cars
        return 0.5 * self.dyn.m * (st.vx[sel] ** 2 + st.vy[sel] ** 2) + 0.5 * self.car.yaw_inertia_kgm2 * st.yaw_rate[sel] ** 2


def _kind(bx: np.ndarray, by: np.ndarray) -> np.ndarray:
    """Contact part from the contact normal in the car's body frame (x forward)."""
    return np.where(
        np.abs(bx) >= np.abs(by),
        np.where(bx > 0, CONTACT_FRONT, CONTACT_REAR),
        CONTACT_SIDE,
    ).astype(np.int8)
