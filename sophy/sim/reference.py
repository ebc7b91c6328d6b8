"""The reference limit lap of a (track, car): a racing line and its quasi-steady-state speed.

1. **Racing line**: the minimum-curvature line (``sophy.sim.racing_line``): lateral offsets on a
   4 m grid minimise ``∫ κ² ds`` of the offset line inside the track widths less
   :func:`line_margin_m`, solved to verified convergence.
2. **Speed profile**: from the car's g-g-v envelope (tyre grip with downforce and load
   sensitivity, engine power, drag, rolling resistance, slope): the cornering limit per point,
   then a forward pass (acceleration) and a backward pass (braking) on the friction ellipse.
3. **Lap time**: the flying lap ``sum ds / v``, and a standing-start lap from s = 0.

Results are cached in memory and on disk (``runs/cache/reference/``) per track and car.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json

import numpy as np

from sophy.core.paths import runs_dir
from sophy.sim import kernel
from sophy.sim.car import GRAVITY, CarParams
from sophy.sim.dynamics import peak_friction
from sophy.sim.racing_line import LINE_SPACING_M, LineSolve, solve_line
from sophy.sim.track import Track

LINE_EDGE_GAP_M = 0.25  # the racing line's tyres keep this far inside the tarmac edge
GRIP_USE = 0.97  # the reference uses this share of the steady-state envelope


@dataclasses.dataclass
class ReferenceLap:
    track: str
    car: str
    offset: np.ndarray  # racing-line lateral offset per track point (m, + left)
    heading: np.ndarray  # racing-line heading per track point (rad)
    curvature: np.ndarray  # racing-line curvature per track point (1/m)
    speed: np.ndarray  # limit speed per track point (m/s)
    path_ds: np.ndarray  # racing-line arc length between consecutive points (m)
    lap_time_s: float  # flying lap
    standing_lap_time_s: float
    at_limit_share: float = float("nan")  # share of the line's stations at a width limit

    @property
    def top_speed_kph(self) -> float:
        return float(self.speed.max() * 3.6)

    @property
    def min_speed_kph(self) -> float:
        return float(self.speed.min() * 3.6)

    def point_times(self) -> np.ndarray:
        """The time from each track point to the next along the racing line (s)."""
        return self.path_ds / (0.5 * (self.speed + np.roll(self.speed, -1)))

    def section_times(self, track: Track) -> list[tuple[str, float]]:
        dt = self.point_times()
        return [(sec.name, float(dt[track.section_id == i].sum())) for i, sec in enumerate(track.sections)]


def line_margin_m(car: CarParams) -> float:
    """How far the racing line's centre keeps from each tarmac edge (m).

    A tyre loses grip (and counts as out) beyond the tarmac plus the kerb, and a car is off course
    with three tyres out. The contact patches sit ``track_width_m / 2`` either side of the car's
    centre, so a line at ``track_width_m / 2 + LINE_EDGE_GAP_M`` keeps all four tyres on tarmac,
    with the gap and the whole kerb (1 m on the shipped tracks) left for tracking error and yaw
    before a single tyre is out. The body may overhang the edge (it does on real kerbs).
    """
    return car.track_width_m / 2 + LINE_EDGE_GAP_M


def slowest_corners(track: Track, ref: ReferenceLap, k: int = 3, apart_m: float = 150.0) -> list[float]:
    """Arc lengths of the ``k`` slowest points of the reference lap, each the minimum of its own
    corner (at least ``apart_m`` from a slower one)."""
    out: list[float] = []
    for i in np.argsort(ref.speed):
        s = float(track.s[i])
        if all(abs((s - o + track.length_m / 2) % track.length_m - track.length_m / 2) >= apart_m for o in out):
            out.append(s)
            if len(out) == k:
                break
    return out


def racing_line(track: Track, margin_m: float) -> tuple[np.ndarray, LineSolve]:
    """Minimum-curvature lateral offsets at every track point (m), and the solve behind them."""
    step = max(1, int(round(LINE_SPACING_M / track.ds_m)))
    idx = np.arange(0, track.n_points, step)
    hi = np.maximum(track.width_left[idx] - margin_m, 0.05)
    lo = -np.maximum(track.width_right[idx] - margin_m, 0.05)
    sol = solve_line(track.x[idx], track.y[idx], track.normal[idx], lo, hi, track.s[idx])
    # Back to every track point by periodic interpolation.
    s_ext = np.concatenate([track.s[idx], [track.length_m]])
    z_ext = np.concatenate([sol.offset, sol.offset[:1]])
    return np.interp(track.s, s_ext, z_ext), sol


def _lateral_limit_table(car: CarParams, consts, v_grid: np.ndarray) -> np.ndarray:
    """Steady-state acceleration the tyres allow at each speed (m/s^2), with downforce."""
    load = (car.mass_kg * GRAVITY + consts.k_down * v_grid**2) / 4
    return GRIP_USE * peak_friction(consts, load) * 4 * load / car.mass_kg


class _Envelope:
    """The car's g-g-v envelope: the tyres' grip by speed (with downforce), and the forward and
    braking accelerations it leaves at a curvature and slope, on the friction ellipse."""

    def __init__(self, car: CarParams):
        self.car, self.consts, self.m = car, kernel.car_consts(car), car.mass_kg
        self.v_grid = np.linspace(1.0, 160.0, 640)
        self.a_grip = _lateral_limit_table(car, self.consts, self.v_grid)
        self.drive_axle = (1 - car.drive_front_share) * car.cg_to_front_m / car.wheelbase_m + (
            car.drive_front_share * car.cg_to_rear_m / car.wheelbase_m
        )

    def corner_speed(self, kabs: np.ndarray) -> np.ndarray:
        """The largest grid speed whose cornering demand the grip allows (the table is monotone enough)."""
        ok = self.v_grid[None, :] ** 2 * kabs[:, None] <= self.a_grip[None, :]
        vmax_idx = np.where(ok.any(1), ok.shape[1] - 1 - np.argmax(ok[:, ::-1], axis=1), 0)
        return self.v_grid[vmax_idx]

    def _ellipse(self, v: float, k: float) -> float:
        g = float(np.interp(v, self.v_grid, self.a_grip))
        return g * np.sqrt(max(0.0, 1.0 - (v * v * k / g) ** 2))

    def accel(self, v: float, k: float, sl: float) -> float:
        car, m = self.car, self.m
        drive = min(car.max_drive_force_n, car.power_w / max(v, 1.0)) / m
        drive = min(drive, car.aid_level * self._ellipse(v, k) * 2 * self.drive_axle)
        return drive - kernel.resistance(self.consts, float(v), 1.0) / m - GRAVITY * sl

    def decel(self, v: float, k: float, sl: float) -> float:
        brake = min(self.car.max_brake_force_n / self.m, self.car.aid_level * self._ellipse(v, k))
        return brake + kernel.resistance(self.consts, float(v), 1.0) / self.m + GRAVITY * sl

    def forward(self, v0: float, k: np.ndarray, d: np.ndarray, sl: np.ndarray, cap: np.ndarray,
                floor: float = 0.0) -> np.ndarray:
        """Speeds at n + 1 points accelerating from ``v0``, never above ``cap`` (the next point's)."""
        n = len(k)
        v = np.empty(n + 1)
        v[0] = v0
        for i in range(n):
            v2 = v[i] ** 2 + 2 * self.accel(max(v[i], floor), k[i], sl[i]) * d[i]
            v[i + 1] = min(np.sqrt(max(v2, 0.0)), cap[(i + 1) % n])
        return v

    def backward(self, vf: np.ndarray, k: np.ndarray, d: np.ndarray, sl: np.ndarray) -> np.ndarray:
        """The forward profile ``vf`` limited by braking into every point from the one after."""
        n = len(k)
        vb = np.empty(n + 1)
        vb[n] = vf[n]
        for i in range(n - 1, -1, -1):
            v2 = vb[i + 1] ** 2 + 2 * self.decel(vb[i + 1], k[i], sl[i]) * d[i]
            vb[i] = min(np.sqrt(max(v2, 0.0)), vf[i])
        return vb


def speed_profile(
    curvature: np.ndarray, ds: np.ndarray, slope: np.ndarray, car: CarParams,
    corner_scale: np.ndarray | None = None,
) -> tuple[np.ndarray, float, float]:
    """QSS limit speeds (m/s) at each point, the flying lap time and the standing lap time.

    ``corner_scale`` (per point, default 1) scales the cornering limit speed before the
    acceleration and braking passes: the built-in AI's learned speed factors
    (:mod:`sophy.sim.ai.limits`) move a corner's speed and so its braking point with it."""
    env = _Envelope(car)
    kabs = np.abs(curvature)
    v_corner = env.corner_speed(kabs)
    if corner_scale is not None:
        v_corner = v_corner * corner_scale
    # The flying lap from the slowest corner, where the speed is known: forward, then braking.
    n = len(curvature)
    order = np.roll(np.arange(n), -int(np.argmin(v_corner)))
    vc, k, d, sl = v_corner[order], kabs[order], ds[order], slope[order]
    v = env.backward(env.forward(vc[0], k, d, sl, vc), k, d, sl)[:n]
    speed = np.empty(n)
    speed[order] = v
    seg_v = 0.5 * (speed + np.roll(speed, -1))
    flying = float(np.sum(ds / np.maximum(seg_v, 0.1)))
    # Standing start from s = 0: forward from rest, never above the flying profile.
    vs = env.forward(0.0, kabs, ds, slope, speed, floor=0.1)
    standing = float(np.sum(ds / np.maximum(0.5 * (vs[:-1] + vs[1:]), 0.1)))
    return speed, flying, standing


_MEMO: dict[str, ReferenceLap] = {}


def cache_key(track: Track, car: CarParams) -> str:
    """The (track, car) key of the on-disk caches: names and a hash of the geometry and the car."""
    blob = json.dumps(dataclasses.asdict(car), sort_keys=True).encode() + track.fingerprint().encode()
    return f"{track.name}_{car.name}_{hashlib.sha1(blob + b'v2').hexdigest()[:12]}"


def reference_lap(track: Track, car: CarParams, use_disk: bool = True) -> ReferenceLap:
    """The cached reference lap for a (track, car)."""
    key = cache_key(track, car)
    if key in _MEMO:
        return _MEMO[key]
    path = runs_dir() / "cache" / "reference" / f"{key}.npz"
    if use_disk and path.is_file():
        try:
            z = np.load(path)
            ref = ReferenceLap(
                track.name, car.name, z["offset"], z["heading"], z["curvature"], z["speed"],
                z["path_ds"], float(z["lap_time_s"]), float(z["standing_lap_time_s"]),
                float(z["at_limit_share"]),
            )
            _MEMO[key] = ref
            return ref
        except (OSError, KeyError, ValueError):
            pass  # a stale or corrupt cache entry is rebuilt
    offset, solve = racing_line(track, line_margin_m(car))
    px = track.x + track.normal[:, 0] * offset
    py = track.y + track.normal[:, 1] * offset
    seg = np.hypot(np.roll(px, -1) - px, np.roll(py, -1) - py)
    heading = np.arctan2(np.roll(py, -1) - np.roll(py, 1), np.roll(px, -1) - np.roll(px, 1))
    dpsi = np.angle(np.exp(1j * (np.roll(heading, -1) - np.roll(heading, 1))))
    curv = dpsi / (seg + np.roll(seg, 1))
    k = max(1, int(round(6.0 / track.ds_m)))
    curv = np.convolve(np.concatenate([curv[-k:], curv, curv[:k]]), np.ones(2 * k + 1) / (2 * k + 1), "valid")
    speed, flying, standing = speed_profile(curv, seg, track.slope, car)
    ref = ReferenceLap(track.name, car.name, offset, heading, curv, speed, seg, flying, standing,
                       solve.at_limit_share)
    _MEMO[key] = ref
    if use_disk:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(".tmp.npz")
            np.savez(
                tmp, offset=offset, heading=heading, curvature=curv, speed=speed, path_ds=seg,
                lap_time_s=flying, standing_lap_time_s=standing, at_limit_share=solve.at_limit_share,
            )
            tmp.replace(path)
        except OSError:
            pass
    return ref
