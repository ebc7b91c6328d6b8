"""Walls: a car whose body crosses a wall is pushed back (1 mm clear of it), loses the speed
into it (a small restitution) and has its speed along it scrubbed; its wall-contact time
accumulates."""

from __future__ import annotations

import numpy as np

from sophy.sim.dynamics import rotate

WALL_RESTITUTION = 0.1
WALL_FRICTION = 0.4
WALL_SCRUB_PER_FRAME = 0.02
#: A car pushed out of a wall is left this far clear of it. Left exactly on the wall, a car
#: resting against it would touch it or not in the next frame on the last bit of its position.
WALL_CLEARANCE_M = 1e-3


class WallsMixin:
    """The wall phase of :class:`sophy.sim.world.World`'s frame (it holds the state)."""

    def _walls(self) -> None:
        st = self.state
        extent = self._half_wid * np.abs(self._rel_cos) + self._half_len * np.abs(self._rel_sin)
        idx = self.track_index
        pen_left = self.lateral + extent - self.track.wall_left[idx]
        pen_right = -self.lateral + extent - self.track.wall_right[idx]
        hit = ((pen_left > 0) | (pen_right > 0)) & self.active
        self.wall_contact_frame[:] = hit
        if not hit.any():
            return
        self.wall_contact |= hit
        k = np.flatnonzero(hit)
        side = np.where(pen_left[k] > 0, 1.0, -1.0)  # +1: left wall
        push = -side * (np.maximum(np.where(side > 0, pen_left[k], pen_right[k]), 0.0) + WALL_CLEARANCE_M)
        nx = -np.sin(self.track_heading[k])  # left normal of the centre line
        ny = np.cos(self.track_heading[k])
        st.x[k] += push * nx
        st.y[k] += push * ny
        self.lateral[k] += push
        # World velocity; remove the component into the wall, then scrub the tangential part.
        cy, sy = np.cos(st.yaw[k]), np.sin(st.yaw[k])
        vwx, vwy = rotate(st.vx[k], st.vy[k], cy, sy)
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
