"""Slipstream: the drag cut is full up to SLIP_NEAR_M behind a car, fading to 0 at SLIP_RANGE_M,
inside a cone that widens behind the leader; it scales with the leader's speed, and only a car on
the same stretch of track (not on a bridge above) gives it."""

from __future__ import annotations

import numpy as np

from sophy.sim.contacts import CONTACT_MAX_ALONG_M
from sophy.sim.dynamics import rotate

SLIP_MAX_CUT = 0.35
SLIP_NEAR_M = 8.0
SLIP_RANGE_M = 35.0
SLIP_CONE_DEG = 6.0
SLIP_FULL_SPEED_MPS = 40.0


class SlipstreamMixin:
    """The slipstream of :class:`sophy.sim.world.World`'s step (it holds the state)."""

    def _slipstream(self) -> None:
        if self.n_cars < 2:
            self.slipstream[:] = 0.0
            return
        st = self.state
        x, y, yaw = self.grid(st.x), self.grid(st.y), self.grid(st.yaw)
        dx = x[:, :, None] - x[:, None, :]  # [w, i, j] = x_i - x_j (follower i, leader j)
        dy = y[:, :, None] - y[:, None, :]
        c, s = np.cos(yaw)[:, None, :], np.sin(yaw)[:, None, :]
        along, side = rotate(dx, dy, c, -s)  # i's position in j's frame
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
