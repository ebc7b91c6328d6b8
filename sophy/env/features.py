"""GT Sophy's observation features (PAPER_NOTES §3), for all agent cars of all worlds at once.

Every feature is a named slice of the observation vector with a declared physical range
``[lo, hi]``. The value is standardised as if uniform on that range:
``(x - (lo + hi) / 2) / ((hi - lo) / sqrt(12))``, so a uniform variable on the range comes out
with mean 0 and std 1 (its bounds map to +-sqrt(3)). Values are then clipped to
``[-CLIP, CLIP]``, so an out-of-range value (a car flying at 120 m/s) saturates rather than
producing a huge input.

Frames: the car's egocentric frame has x forward, y to the **left**, z up, origin at the car's
centre of mass. Body velocity and acceleration use the same axes.

Course points: ``n_course_points`` points on each of the left edge, the centre line and the
right edge, at centre-line distances ``span * i / (n - 1)``, ``i = 0..n-1``, ahead of the car's
projection. ``span = max(lookahead_s * speed, min_span_m)``: about 6 s of travel, but at least
``min_span_m`` (60 m by default) so a car at a standstill still sees the next corner entry.

Nearby cars: up to ``max_nearby`` other active cars whose signed centre-line distance from the
agent lies in ``[-rear_m, +forward_m]`` (default 8 cars, 40 m behind to 80 m ahead), ordered by
the absolute distance. Each has its relative position, velocity and acceleration in the agent's
egocentric frame (x, y) and a presence flag; absent slots are zero with presence 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sophy.env.kernels import CLIP
from sophy.sim.car import GRAVITY, CarParams
from sophy.sim.dynamics import rotate
from sophy.sim.track import Track
from sophy.sim.world import SLIP_MAX_CUT, World


@dataclass(frozen=True)
class Feature:
    """A named block of the observation. ``lo``/``hi`` are scalars or one value per element."""

    name: str
    size: int
    lo: float | tuple[float, ...]
    hi: float | tuple[float, ...]
    unit: str
    description: str

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return (np.broadcast_to(np.asarray(self.lo, np.float64), (self.size,)),
                np.broadcast_to(np.asarray(self.hi, np.float64), (self.size,)))


@dataclass
class FeatureConfig:
    n_course_points: int = 60
    lookahead_s: float = 6.0
    min_span_m: float = 60.0
    max_nearby: int = 8
    forward_m: float = 80.0
    rear_m: float = 40.0
    #: Upper end of the declared speed range (m/s); course-point ranges follow from it.
    max_speed_mps: float = 100.0


@dataclass
class FeatureSpec:
    features: list[Feature]
    config: FeatureConfig = field(default_factory=FeatureConfig)

    @classmethod
    def default(cls, config: FeatureConfig | None = None, car: CarParams | None = None) -> "FeatureSpec":
        return cls(build_features(config or FeatureConfig(), car), config or FeatureConfig())

    @property
    def size(self) -> int:
        return sum(f.size for f in self.features)

    def slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for f in self.features:
            out[f.name] = slice(start, start + f.size)
            start += f.size
        return out

    def ranges(self) -> tuple[np.ndarray, np.ndarray]:
        lo = np.concatenate([f.bounds()[0] for f in self.features])
        hi = np.concatenate([f.bounds()[1] for f in self.features])
        return lo, hi

    def table(self) -> list[dict]:
        rows = []
        for f, sl in zip(self.features, self.slices().values()):
            lo, hi = f.bounds()
            rows.append({"name": f.name, "slice": f"{sl.start}:{sl.stop}", "size": f.size,
                         "lo": float(lo.min()), "hi": float(hi.max()),
                         "unit": f.unit, "description": f.description})
        return rows


def build_features(cfg: FeatureConfig, car: CarParams | None = None) -> list[Feature]:
    v = cfg.max_speed_mps
    load_hi = (car.mass_kg if car else 1500.0) * GRAVITY  # one tyre carrying the whole car's weight
    steer_hi = car.max_steer_rad if car else math.radians(20.0)
    k = cfg.n_course_points
    course_lo, course_hi = course_point_ranges(cfg)
    return [
        Feature("velocity", 3, -v, v, "m/s", "body-frame velocity (forward, left, up)"),
        Feature("angular_velocity", 3, -3.0, 3.0, "rad/s", "roll, pitch and yaw rates"),
        Feature("acceleration", 3, -40.0, 40.0, "m/s^2", "body-frame acceleration (forward, left, up)"),
        Feature("tyre_load", 4, 0.0, load_hi, "N", "vertical load per tyre (fl, fr, rl, rr)"),
        Feature("slip_angle", 4, -0.6, 0.6, "rad", "slip angle per tyre from its forward direction"),
        Feature("progress", 2, -1.0, 1.0, "", "sin and cos of 2 pi s / lap length"),
        Feature("inclination", 2, -0.25, 0.25, "rad", "surface pitch along and roll across the car"),
        Feature("heading_to_centre_line", 2, -1.0, 1.0, "", "sin and cos of the heading relative to the centre line"),
        Feature("course_left", 3 * k, course_lo, course_hi, "m", f"{k} egocentric (x, y, z) points on the left edge"),
        Feature("course_centre", 3 * k, course_lo, course_hi, "m", f"{k} egocentric (x, y, z) points on the centre line"),
        Feature("course_right", 3 * k, course_lo, course_hi, "m", f"{k} egocentric (x, y, z) points on the right edge"),
        Feature("wall_contact", 1, 0.0, 1.0, "flag", "touched a barrier during the last step"),
        Feature("off_course", 1, 0.0, 1.0, "flag", "3 or more tyres out of bounds"),
        Feature("steering", 1, -steer_hi, steer_hi, "rad", "road-wheel angle last applied"),
        Feature("throttle", 1, 0.0, 1.0, "", "throttle last applied"),
        Feature("brake", 1, 0.0, 1.0, "", "brake last applied"),
        Feature("car_contact", 1, 0.0, 1.0, "flag", "touched another car during the last step"),
        Feature("slipstream", 1, 0.0, SLIP_MAX_CUT, "", "drag cut from the cars ahead"),
        Feature("nearby_position", 2 * cfg.max_nearby, -cfg.forward_m, cfg.forward_m, "m",
                f"egocentric (x, y) of up to {cfg.max_nearby} cars within {cfg.rear_m:g} m behind / {cfg.forward_m:g} m ahead, nearest first"),
        Feature("nearby_velocity", 2 * cfg.max_nearby, -30.0, 30.0, "m/s", "their velocity relative to the agent, egocentric"),
        Feature("nearby_acceleration", 2 * cfg.max_nearby, -40.0, 40.0, "m/s^2", "their acceleration relative to the agent, egocentric"),
        Feature("nearby_present", cfg.max_nearby, 0.0, 1.0, "flag", "1 where the slot holds a car"),
    ]


def course_point_ranges(cfg: FeatureConfig) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Per-point (x, y, z) ranges of one course line, widening with the point's index.

    Point i lies at most ``reach * i / (k - 1)`` ahead, with ``reach = lookahead_s * max_speed``.
    One range for all 60 points would be +-600 m, where a 3 m lateral offset near the car is
    0.01 std; ranges that grow with the index keep the near points well resolved.
    """
    reach = cfg.lookahead_s * cfg.max_speed_mps
    frac = np.arange(cfg.n_course_points) / max(cfg.n_course_points - 1, 1)
    ahead = np.maximum(reach, cfg.min_span_m) * frac
    lo = np.stack([np.full_like(ahead, -20.0), -(20.0 + 0.5 * ahead), -(3.0 + 0.1 * ahead)], axis=1)
    hi = np.stack([ahead + 20.0, 20.0 + 0.5 * ahead, 3.0 + 0.1 * ahead], axis=1)
    return tuple(lo.reshape(-1)), tuple(hi.reshape(-1))


def standardise(raw: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``(x - mean) / std`` of a uniform variable on ``[lo, hi]``, clipped to ``[-CLIP, CLIP]``."""
    z = (raw - (lo + hi) / 2.0) * (math.sqrt(12.0) / (hi - lo))
    return np.clip(z, -CLIP, CLIP)


class FeatureComputer:
    """Computes the standardised observation of chosen cars of a :class:`World` in one call."""

    def __init__(self, world: World, config: FeatureConfig | None = None):
        self.world = world
        self.config = cfg = config or FeatureConfig()
        self.spec = FeatureSpec.default(cfg, world.car)
        self.slices = self.spec.slices()
        lo, hi = self.spec.ranges()
        self._mean = ((lo + hi) / 2).astype(np.float32)
        self._inv_std = (math.sqrt(12.0) / (hi - lo)).astype(np.float32)
        track: Track = world.track
        # Course lines sampled every ds/4 (nearest point: at most ds/8 along the track off), in
        # homogeneous (x, y, z, 1) rows, one table per line, float32. The egocentric transform
        # is then one batched [k, 4] @ [4, 3] matmul per car and line, with no interpolation.
        self._sub = 4
        s_fine = np.arange(track.n_points * self._sub) * (track.ds_m / self._sub)
        z = track.interp(track.z, s_fine)
        one = np.ones_like(z)
        left = track.position(s_fine, track.interp(track.width_left, s_fine))
        centre = track.position(s_fine, 0.0)
        right = track.position(s_fine, -track.interp(track.width_right, s_fine))
        self._lines = [np.ascontiguousarray(np.column_stack([x, y, z, one]), np.float32) for x, y in (left, centre, right)]
        self._inv_fine_ds = self._sub / track.ds_m
        self._frac = np.arange(cfg.n_course_points) / max(cfg.n_course_points - 1, 1)
        self._dslope = np.gradient(track.slope, track.ds_m)
        self._dbank = np.gradient(track.bank, track.ds_m)
        self._packs = self._kernel_packs() if world.backend == "numba" else None

    def _kernel_packs(self) -> tuple:
        """The compiled path's arguments (``env/kernels.py``: views of the world's arrays), its
        scratch, and the kernel itself, all made once."""
        from sophy.env import kernels

        w, st, track, cfg = self.world, self.world.state, self.world.track, self.config
        assert tuple(self.slices) == kernels.FEATURE_ORDER, "features.py and env/kernels.py disagree on the blocks"
        starts = np.array([sl.start for sl in self.slices.values()], np.int64)
        return (
            (st.vx, st.vy, st.yaw_rate, st.yaw, st.ax, st.ay, st.tyre_load, st.slip_angle, st.steer, st.throttle,
             st.brake, st.x, st.y),
            (w.track_index, w.track_heading, w.s, w.wall_contact, w.off_course, w.slipstream, w.distance_m, w.active),
            (track.slope, track.bank, self._dbank, self._dslope, track.z),
            (float(track.length_m), float(self._inv_fine_ds), float(cfg.lookahead_s), float(cfg.min_span_m),
             float(cfg.rear_m), float(cfg.forward_m)),
            np.ascontiguousarray(np.stack(self._lines, axis=1)[:, :, :3]), self._frac.astype(np.float64), w.contact, starts,
            self._mean, self._inv_std, (int(w.n_cars), int(cfg.max_nearby)),
        ), (np.empty(w.n_cars, np.int64), np.empty(w.n_cars)), kernels.features

    def _run_kernel(self, cars: np.ndarray, standardise: bool, out: np.ndarray | None) -> np.ndarray:
        args, scratch, kernel = self._packs
        direct = out is not None and out.dtype == np.float32 and out.flags.c_contiguous
        dest = out if direct else np.empty((len(cars), self.size), np.float32)
        kernel(dest, np.ascontiguousarray(cars, np.int64), *args, standardise, *scratch)
        if out is not None and not direct:
            out[:] = dest
            return out
        return dest

    @property
    def size(self) -> int:
        return self.spec.size

    def raw(self, cars: np.ndarray) -> np.ndarray:
        """Unstandardised float32 features ``[len(cars), size]`` for flat car indices ``cars``."""
        if self._packs is not None:
            return self._run_kernel(cars, False, None)
        return self.raw_numpy(cars)

    def raw_numpy(self, cars: np.ndarray) -> np.ndarray:
        """:meth:`raw` by whole-array numpy calls: the reference of the compiled path."""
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
        self._course_points(cars, out)
        out[:, sl["wall_contact"]][:, 0] = w.wall_contact[cars]
        out[:, sl["off_course"]][:, 0] = w.off_course[cars]
        out[:, sl["steering"]][:, 0] = st.steer[cars]
        out[:, sl["throttle"]][:, 0] = st.throttle[cars]
        out[:, sl["brake"]][:, 0] = st.brake[cars]
        contact_any = w.contact.reshape(w.n, w.n_cars).any(axis=1)
        out[:, sl["car_contact"]][:, 0] = contact_any[cars]
        out[:, sl["slipstream"]][:, 0] = w.slipstream[cars]
        if w.n_cars > 1 and cfg.max_nearby > 0:
            self._nearby(cars, out)
        return out

    def __call__(self, cars: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Standardised, clipped float32 observations ``[len(cars), size]``."""
        if self._packs is not None:
            return self._run_kernel(cars, True, out)
        z = self.raw(cars)
        z -= self._mean
        z *= self._inv_std
        np.clip(z, -CLIP, CLIP, out=z)
        if out is not None:
            out[:] = z
            return out
        return z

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
        for line, table in enumerate(self._lines):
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
