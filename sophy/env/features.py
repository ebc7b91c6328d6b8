"""GT Sophy's observation features (docs/paper.md §3), for all agent cars of all worlds at once.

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

from sophy.env.layout import CLIP, FEATURE_ORDER
from sophy.sim.car import GRAVITY, CarParams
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
    blocks = [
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
    by_name = {f.name: f for f in blocks}
    if set(by_name) != set(FEATURE_ORDER):
        raise RuntimeError("the feature blocks and sophy/env/layout.py's FEATURE_ORDER name different blocks")
    return [by_name[name] for name in FEATURE_ORDER]  # the layout's order, which the kernel writes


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
        # The course lines sampled every ds/4 (the nearest point is at most ds/8 along the track
        # off), (x, y, z) rows in float32, ``[points, 3 lines, 3]``: a course point is a look-up.
        self._sub = 4
        s_fine = np.arange(track.n_points * self._sub) * (track.ds_m / self._sub)
        z = track.interp(track.z, s_fine)
        left = track.position(s_fine, track.interp(track.width_left, s_fine))
        centre = track.position(s_fine, 0.0)
        right = track.position(s_fine, -track.interp(track.width_right, s_fine))
        self._lines = np.ascontiguousarray(np.stack([np.column_stack([x, y, z]) for x, y in (left, centre, right)], 1),
                                           np.float32)
        self._inv_fine_ds = self._sub / track.ds_m
        self._frac = np.arange(cfg.n_course_points) / max(cfg.n_course_points - 1, 1)
        self._dslope = np.gradient(track.slope, track.ds_m)
        self._dbank = np.gradient(track.bank, track.ds_m)
        self._packs = self._kernel_packs()

    def _kernel_packs(self) -> tuple:
        """The compiled path's arguments (``env/kernels.py``: views of the world's arrays), its
        scratch, and the kernel itself, all made once."""
        from sophy.env import kernels

        w, track, cfg = self.world, self.world.track, self.config
        starts = np.array([sl.start for sl in self.slices.values()], np.int64)
        ft = kernels.FeatureTrack(
            slope=track.slope, bank=track.bank, dbank=self._dbank, dslope=self._dslope, z=track.z,
            lines=self._lines, frac=self._frac.astype(np.float64))
        fp = kernels.FeatureParams(
            length=float(track.length_m), inv_fine_ds=float(self._inv_fine_ds), lookahead_s=float(cfg.lookahead_s),
            min_span_m=float(cfg.min_span_m), rear_m=float(cfg.rear_m), forward_m=float(cfg.forward_m),
            n_cars=int(w.n_cars), max_nearby=int(cfg.max_nearby))
        return (w.arrays, w.contact, ft, fp, starts, self._mean, self._inv_std), \
            (np.empty(w.n_cars, np.int64), np.empty(w.n_cars)), kernels.features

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
        return self._run_kernel(cars, False, None)

    def __call__(self, cars: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Standardised, clipped float32 observations ``[len(cars), size]``."""
        return self._run_kernel(cars, True, out)
