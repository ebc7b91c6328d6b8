"""Slow references of the env's compiled kernels (``sophy/env/kernels.py``): the observation
features and the reward components by whole-array numpy calls, one function per computer
method, written from the definitions in ``sophy/env/features.py`` and ``sophy/env/rewards.py``
(docs/paper.md §3 and §4). ``tests/test_env_kernels.py`` holds the kernels to them; nothing in
``sophy`` runs them."""

import numpy as np

from sophy.env.rewards import RaceSnapshot
from sophy.sim.dynamics import rotate
from sophy.sim.world import CONTACT_FRONT, CONTACT_REAR, CONTACT_SIDE


def swiping(lateral_i, lateral_j, vlat_i, vlat_j):
    """Car i closes in on car j across the track at least as fast as j on i (broadcasting)."""
    towards = np.sign(lateral_j - lateral_i)
    return towards * vlat_i >= -towards * vlat_j


def unsporting(contact, kind, ahead, on_straight, swipe):
    """The unsporting rule (docs/paper.md §4) elementwise: on a straight, rear-ending a car ahead
    or side-swiping; in a curve, any contact but being rear-ended."""
    rear_ended = (kind == CONTACT_REAR) & ~ahead
    straight_foul = ((kind == CONTACT_FRONT) & ahead) | ((kind == CONTACT_SIDE) & swipe)
    return contact & np.where(on_straight, straight_foul, ~rear_ended)


def features_raw(self, cars: np.ndarray) -> np.ndarray:
    """``FeatureComputer.raw`` (``self``) by whole-array numpy calls."""
    w, st, track, cfg = self.world, self.world.state, self.world.track, self.config
    n = len(cars)
    out = np.zeros((n, self.size), np.float32)
    sl = self.slices
    vx, vy, yaw_rate = st.vx[cars], st.vy[cars], st.yaw_rate[cars]
    idx = w.track_index[cars]
    rel = np.angle(np.exp(1j * (st.yaw[cars] - w.track_heading[cars])))
    c_rel, s_rel = np.cos(rel), np.sin(rel)
    slope = track.slope[idx]
    bank = track.bank[idx]
    pitch = slope * c_rel + bank * s_rel
    roll = bank * c_rel - slope * s_rel
    v_along = rotate(vx, vy, c_rel, s_rel)[0]  # speed along the centre line
    out[:, sl["velocity"]] = np.column_stack([vx, vy, v_along * slope])
    out[:, sl["angular_velocity"]] = np.column_stack(
        [v_along * self._dbank[idx], v_along * self._dslope[idx], yaw_rate])
    out[:, sl["acceleration"]] = np.column_stack([st.ax[cars], st.ay[cars], v_along**2 * self._dslope[idx]])
    out[:, sl["tyre_load"]] = st.tyre_load[cars]
    out[:, sl["slip_angle"]] = st.slip_angle[cars]
    phase = 2 * np.pi * w.s[cars] / track.length_m
    out[:, sl["progress"]] = np.column_stack([np.sin(phase), np.cos(phase)])
    out[:, sl["inclination"]] = np.column_stack([pitch, roll])
    out[:, sl["heading_to_centre_line"]] = np.column_stack([s_rel, c_rel])
    _course_points(self, cars, out)
    out[:, sl["wall_contact"]][:, 0] = w.wall_contact[cars]
    out[:, sl["off_course"]][:, 0] = w.off_course[cars]
    out[:, sl["steering"]][:, 0] = st.steer[cars]
    out[:, sl["throttle"]][:, 0] = st.throttle[cars]
    out[:, sl["brake"]][:, 0] = st.brake[cars]
    contact_any = w.contact.reshape(w.n, w.n_cars).any(axis=1)
    out[:, sl["car_contact"]][:, 0] = contact_any[cars]
    out[:, sl["slipstream"]][:, 0] = w.slipstream[cars]
    if w.n_cars > 1 and cfg.max_nearby > 0:
        _nearby(self, cars, out)
    return out


def _course_points(self, cars: np.ndarray, out: np.ndarray) -> None:
    w, st, track, cfg = self.world, self.world.state, self.world.track, self.config
    n, k = len(cars), cfg.n_course_points
    speed = np.hypot(st.vx[cars], st.vy[cars])
    span = np.maximum(cfg.lookahead_s * speed, cfg.min_span_m)
    u = (np.mod(w.s[cars], track.length_m)[:, None] + span[:, None] * self._frac[None, :]) * self._inv_fine_ds
    idx = np.rint(u).astype(np.int64) % (track.n_points * self._sub)
    yaw = st.yaw[cars]
    c, s = np.cos(yaw), np.sin(yaw)
    x, y, z = st.x[cars], st.y[cars], track.z[w.track_index[cars]]
    m = np.zeros((n, 4, 3), np.float32)  # world (x, y, z, 1) -> egocentric (x, y, z)
    m[:, 0, 0], m[:, 0, 1] = c, -s
    m[:, 1, 0], m[:, 1, 1] = s, c
    m[:, 2, 2] = 1.0
    m[:, 3, 0] = -(x * c + y * s)
    m[:, 3, 1] = x * s - y * c
    m[:, 3, 2] = -z
    block = out[:, self.slices["course_left"].start : self.slices["course_right"].stop].reshape(n, 3, k, 3)
    ones = np.ones((self._lines.shape[0], 1), np.float32)
    for line in range(3):  # (x, y, z, 1) rows of each line, times the world-to-car matrix
        table = np.concatenate([self._lines[:, line], ones], axis=1)
        np.matmul(np.take(table, idx, axis=0), m, out=block[:, line])

def _nearby(self, cars: np.ndarray, out: np.ndarray) -> None:
    w, st, cfg = self.world, self.world.state, self.config
    c = w.n_cars
    world_of = cars // c
    others = world_of[:, None] * c + np.arange(c)[None, :]  # [n, C] flat indices
    L = w.track.length_m
    gap = np.mod(w.distance_m[others] - w.distance_m[cars][:, None] + L / 2, L) - L / 2
    inside = (gap >= -cfg.rear_m) & (gap <= cfg.forward_m) & w.active[others] & (others != cars[:, None])
    key = np.where(inside, np.abs(gap), np.inf)
    k = min(cfg.max_nearby, c - 1)
    order = np.argsort(key, axis=1, kind="stable")[:, :k]
    pick = np.take_along_axis(others, order, axis=1)  # [n, k]
    present = np.take_along_axis(inside, order, axis=1)
    c, s = np.cos(st.yaw), np.sin(st.yaw)  # every car once, then gathered
    vxw, vyw = rotate(st.vx, st.vy, c, s)
    axw, ayw = rotate(st.ax, st.ay, c, s)
    ci, si = c[cars][:, None], s[cars][:, None]

    def ego(field_x, field_y):
        dx = field_x[pick] - field_x[cars][:, None]
        dy = field_y[pick] - field_y[cars][:, None]
        return rotate(dx, dy, ci, -si)

    px, py = ego(st.x, st.y)
    rvx, rvy = ego(vxw, vyw)
    rax, ray = ego(axw, ayw)
    n = len(cars)
    for name, (a, b) in (("nearby_position", (px, py)), ("nearby_velocity", (rvx, rvy)),
                         ("nearby_acceleration", (rax, ray))):
        block = out[:, self.slices[name]].reshape(n, cfg.max_nearby, 2)  # a view into out
        block[:, :k, 0] = np.where(present, a, 0.0)
        block[:, :k, 1] = np.where(present, b, 0.0)
    out[:, self.slices["nearby_present"]][:, :k] = present


def reward_components(self, before: RaceSnapshot, cars: np.ndarray) -> dict[str, np.ndarray]:
    """``RewardComputer.components`` (``self``) by whole-array numpy calls."""
    w, st = self.world, self.world.state
    kph = 3.6 * np.hypot(st.vx[cars], st.vy[cars])
    section = w.section[cars]
    off = w.off_course[cars]
    d_off = w.off_course_time[cars] - before.off_course_time[cars]
    d_wall = w.wall_time[cars] - before.wall_time[cars]
    double = np.where(self.section_masks["off_course_double"][section], 2.0, 1.0)
    out = {
        "progress": np.where(off, 0.0, w.distance_m[cars] - before.distance_m[cars]),
        "off_course": -d_off * kph**2,
        "off_course_linear": -d_off * kph * double,
        "wall": -d_wall * kph**2,
        "tyre_slip": -(np.minimum(np.abs(st.slip_ratio[cars]), 1.0) * np.abs(st.slip_angle[cars])).sum(axis=1),
    }
    if w.n_cars < 2:
        for k in ("passing", "collision", "rear_end", "unsporting"):
            out[k] = np.zeros(len(cars))
        return out
    out.update(_pairs(self, before, cars))
    return out


def _pairs(self, before: RaceSnapshot, cars: np.ndarray) -> dict[str, np.ndarray]:
    """The four components that look at other cars."""
    w, st, cfg = self.world, self.world.state, self.config
    c = w.n_cars
    section = w.section[cars]
    out = {}
    world_of = cars // c
    slot = cars % c
    others = world_of[:, None] * c + np.arange(c)[None, :]  # [n, C]
    L = w.track.length_m
    wrap = lambda d: np.mod(d + L / 2, L) - L / 2  # noqa: E731
    gap_before = wrap(before.distance_m[others] - before.distance_m[cars][:, None])
    gap_after = wrap(w.distance_m[others] - w.distance_m[cars][:, None])
    real = w.active[others] & (others != cars[:, None])
    window = lambda g: (g >= -cfg.behind_m) & (g <= cfg.ahead_m)  # noqa: E731
    counted = real & (window(gap_before) | window(gap_after))
    passing = np.where(counted, gap_before - gap_after, 0.0).sum(axis=1)
    out["passing"] = np.where(self.section_masks["passing_off"][section], 0.0, passing)
    contact = w.contact[world_of, slot] & real  # [n, C]
    kind = w.contact_kind[world_of, slot]  # the agent's part touching car j
    out["collision"] = -contact.any(axis=1).astype(np.float64)
    vxw, vyw = rotate(st.vx, st.vy, np.cos(st.yaw), np.sin(st.yaw))
    dv2 = (vxw[others] - vxw[cars][:, None]) ** 2 + (vyw[others] - vyw[cars][:, None]) ** 2
    ahead = gap_after > 0
    out["rear_end"] = -np.where(contact & ahead, dv2, 0.0).sum(axis=1)
    vlat = w.lateral_speed()
    swipe = swiping(w.lateral[cars][:, None], w.lateral[others], vlat[cars][:, None], vlat[others])
    foul = unsporting(contact, kind, ahead, self._straight[section][:, None], swipe)
    out["unsporting"] = -foul.any(axis=1).astype(np.float64)
    return out
