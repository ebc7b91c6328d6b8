"""Tracks: a closed centre line with widths, elevation, banking, walls and named sections.

A track is data. It is built either from YAML segments (``track_build.py``: straights and arcs
joined by smooth curvature transitions) or from a closed-loop CSV of
``x_m,y_m,w_tr_right_m,w_tr_left_m`` rows, the format of open track databases (``track_io.py``,
which also holds the registry of named tracks). Either way it is resampled to a uniform spacing
``ds_m`` and stored as flat arrays indexed by centre-line point; this module holds the geometry:
the :class:`Track`, its interpolation and its automatic sections.

Conventions
-----------
- ``s`` is arc length along the centre line in metres, in ``[0, length_m)``; the start/finish
  line is at ``s = 0``.
- The lateral offset ``n`` is positive to the left of the driving direction.
- ``width_left``/``width_right`` are the distances from the centre line to the edge of the
  tarmac. A kerb/run-off margin ``kerb_m`` beyond each edge still counts as in bounds (as GT
  judges it). Beyond the margin the surface has lower grip (``grass_grip``). Walls stand at
  ``wall_left``/``wall_right`` from the centre line.
- Section kinds are ``straight``, ``curve`` or ``chicane``; reward rules read them.
- ``bank`` (rad, from a segment's ``bank`` in degrees) > 0 raises the right edge, which helps a
  left-hand turn.
"""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np

from sophy.core.errors import TrackError
from sophy.sim import kernel

SECTION_KINDS = ("straight", "curve", "chicane")


@dataclasses.dataclass(frozen=True)
class Section:
    name: str
    kind: str
    s_start: float
    s_end: float  # may be < s_start for a section that wraps over the line

    def contains(self, s: np.ndarray, length_m: float) -> np.ndarray:
        if self.s_start <= self.s_end:
            return (s >= self.s_start) & (s < self.s_end)
        return (s >= self.s_start) | (s < self.s_end)


class Track:
    """A closed circuit sampled at a uniform spacing.

    Arrays (all length ``n_points``): ``x, y, z, heading, curvature, width_left, width_right,
    wall_left, wall_right, bank, slope, section_id``.
    """

    def __init__(
        self,
        name: str,
        x: np.ndarray,
        y: np.ndarray,
        width_left: np.ndarray,
        width_right: np.ndarray,
        *,
        z: np.ndarray | None = None,
        bank: np.ndarray | None = None,
        wall_offset: np.ndarray | float = 4.0,
        sections: list[Section] | None = None,
        kerb_m: float = 1.0,
        grass_grip: float = 0.6,
        default_car: str = "gt3",
        stated_length_m: float | None = None,
        description: str = "",
        masks: dict[str, list[str]] | None = None,
        ai_pace: float = 0.88,
        default_reward: str = "maggiore",
        default_scenarios: str = "time_trial",
    ):
        self.name = name
        self._set_geometry(x, y, width_left, width_right, z, bank, wall_offset, kerb_m)
        self.grass_grip = float(grass_grip)
        self.default_car = default_car
        self.default_reward = default_reward
        self.default_scenarios = default_scenarios
        self.stated_length_m = stated_length_m
        self.description = description
        self.masks = dict(masks or {})
        self.ai_pace = float(ai_pace)
        self._set_sections(sections or auto_sections(self.s, self.curvature, self.length_m))
        # Search window for the local projection: generous for one 1/60 s frame at 150 m/s
        # (2.5 m); a car that moved further is caught by the edge test and searched globally.
        self.search_window = int(np.clip(np.ceil(5.0 / self.ds_m), 3, 64))

    def _set_geometry(self, x, y, width_left, width_right, z, bank, wall_offset, kerb_m) -> None:
        """Resample every field uniformly in arc length, then the walls, tangents, normals,
        curvature and slope."""
        name = self.name
        n = len(x)
        if n < 16:
            raise TrackError(f"track {name!r}: needs at least 16 centre-line points, got {n}")
        x = np.asarray(x, np.float64)
        y = np.asarray(y, np.float64)
        seg = np.hypot(np.roll(x, -1) - x, np.roll(y, -1) - y)
        if not np.all(np.isfinite(seg)) or seg.min() <= 1e-6:
            raise TrackError(f"track {name!r}: centre line has repeated or non-finite points")
        self.length_m = float(seg.sum())
        self.n_points = n
        self.ds_m = self.length_m / n
        # Resample uniformly in arc length, so that point i sits exactly at s = i * ds_m.
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        self.s = np.arange(n) * self.ds_m

        def uniform(v: np.ndarray | float | None, default: float = 0.0) -> np.ndarray:
            v = np.broadcast_to(np.asarray(default if v is None else v, np.float64), (n,))
            return np.interp(self.s, cum, np.append(v, v[0]))

        self.x, self.y = uniform(x), uniform(y)
        self.z = uniform(z)
        self.bank = uniform(bank)
        self.width_left = uniform(width_left)
        self.width_right = uniform(width_right)
        if np.any(self.width_left <= 0) or np.any(self.width_right <= 0):
            raise TrackError(f"track {name!r}: widths must be positive")
        wall = uniform(wall_offset)
        self.kerb_m = float(kerb_m)
        # Walls sit beyond the kerb margin so that in-bounds driving never touches them.
        wall = np.maximum(wall, self.kerb_m + 1.0)
        self.wall_left = self.width_left + wall
        self.wall_right = self.width_right + wall
        # Tangents from central differences: smooth and well defined on a closed loop.
        tx = np.roll(self.x, -1) - np.roll(self.x, 1)
        ty = np.roll(self.y, -1) - np.roll(self.y, 1)
        self.heading = np.arctan2(ty, tx)
        dpsi = np.angle(np.exp(1j * (np.roll(self.heading, -1) - np.roll(self.heading, 1))))
        self.curvature = dpsi / (2 * self.ds_m)
        self.slope = (np.roll(self.z, -1) - np.roll(self.z, 1)) / (2 * self.ds_m)
        self.tangent = np.stack([np.cos(self.heading), np.sin(self.heading)], axis=1)
        self.normal = np.stack([-self.tangent[:, 1], self.tangent[:, 0]], axis=1)  # left

    def _set_sections(self, sections: list[Section]) -> None:
        """The sections, and each point's section index (a later section wins an overlap)."""
        self.sections = sections
        self.section_id = np.zeros(self.n_points, np.int64)
        for i, sec in enumerate(sections):
            if sec.kind not in SECTION_KINDS:
                raise TrackError(
                    f"track {self.name!r}: section {sec.name!r} has kind {sec.kind!r}; "
                    f"expected one of {SECTION_KINDS}"
                )
            self.section_id[sec.contains(self.s, self.length_m)] = i
        self.section_kind_id = np.array([SECTION_KINDS.index(sec.kind) for sec in sections], np.int64)
        self.straight = np.array([sec.kind == "straight" for sec in sections])  # per section

    # ------------------------------------------------------------------ look-ups
    def section_names(self) -> list[str]:
        return [sec.name for sec in self.sections]

    def section_index(self, name: str) -> int:
        for i, sec in enumerate(self.sections):
            if sec.name == name:
                return i
        raise TrackError(f"track {self.name!r} has no section {name!r}; has {self.section_names()}")

    def wrap(self, s: np.ndarray) -> np.ndarray:
        return np.mod(s, self.length_m)

    def along_gap(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """How far ``a`` is ahead of ``b`` along the lap, the shorter way (signed, m; arc lengths or
        distances): the array form of :func:`sophy.sim.kernel.along_gap`."""
        return np.mod(a - b + self.length_m / 2, self.length_m) - self.length_m / 2

    def interp(self, field: np.ndarray, s: np.ndarray, angle: bool = False) -> np.ndarray:
        """Periodic linear interpolation of a per-point field at arc lengths ``s`` (any shape)."""
        s = np.asarray(s, np.float64)
        out = np.empty(s.shape)
        kernel.interp_many(np.asarray(field), s.reshape(-1), self.length_m, self.ds_m, angle, out.reshape(-1))
        return out if out.ndim else out[()]

    def interp_angle(self, field: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Periodic interpolation of a per-point angle field (radians), across the +-pi seam."""
        return self.interp(field, s, angle=True)

    def interp_heading(self, s: np.ndarray) -> np.ndarray:
        return self.interp_angle(self.heading, s)

    def position(self, s: np.ndarray, n: np.ndarray | float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """World (x, y) of the point at arc length ``s`` and lateral offset ``n``."""
        psi = self.interp_heading(s)
        x = self.interp(self.x, s) - np.sin(psi) * n
        y = self.interp(self.y, s) + np.cos(psi) * n
        return x, y


    # ------------------------------------------------------------------ helpers
    def edges(self) -> tuple[np.ndarray, np.ndarray]:
        """Left and right edge polylines, each ``[n_points, 2]``."""
        return self.lateral_xy(self.width_left), self.lateral_xy(-self.width_right)

    def lateral_xy(self, offset_m: np.ndarray) -> np.ndarray:
        """The points ``offset_m`` to the left of the centre line (one per track point, + left),
        ``[n_points, 2]``: a racing line from its offsets, or a kerb's inner edge."""
        return np.stack([self.x, self.y], axis=1) + self.normal * np.asarray(offset_m, float)[:, None]

    def fingerprint(self) -> str:
        h = hashlib.sha1()
        for a in (self.x, self.y, self.z, self.width_left, self.width_right):
            h.update(np.ascontiguousarray(a, np.float64).tobytes())
        return h.hexdigest()[:16]

    def crossings(self, min_apart_m: float = 200.0) -> list[tuple[float, float]]:
        """Where the track passes over itself (a bridge, as at Suzuka): pairs ``(s_a, s_b)`` of
        points at least ``min_apart_m`` apart along the lap whose tarmac overlaps in x, y. Cars
        there touch only when close along the track as well (``World``'s contacts, slipstream)."""
        step = max(1, int(round(4.0 / self.ds_m)))
        idx = np.arange(0, self.n_points, step)
        xy = np.stack([self.x[idx], self.y[idx]], axis=1)
        reach = (self.width_left + self.width_right)[idx]
        d = np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
        ds = np.abs(self.s[idx][:, None] - self.s[idx][None, :])
        apart = np.minimum(ds, self.length_m - ds) >= min_apart_m
        close = apart & (d < 0.5 * (reach[:, None] + reach[None, :])) & np.triu(np.ones_like(apart), 1)
        out: list[tuple[float, float]] = []

        def near(p: float, q: float) -> bool:
            return abs((p - q + self.length_m / 2) % self.length_m - self.length_m / 2) < min_apart_m

        for i, j in zip(*np.nonzero(close)):
            a, b = float(self.s[idx[i]]), float(self.s[idx[j]])
            if not any((near(a, pa) and near(b, pb)) or (near(a, pb) and near(b, pa)) for pa, pb in out):
                k = np.argmin(np.where(close[i], d[i], np.inf))  # the nearest pass of this cluster
                out.append((a, float(self.s[idx[k]])))
        return out

    def elevation_range_m(self) -> float:
        return float(self.z.max() - self.z.min())

    def __repr__(self) -> str:
        return f"Track({self.name!r}, {self.length_m:.0f} m, {len(self.sections)} sections)"


# ---------------------------------------------------------------------- sections
def auto_sections(s: np.ndarray, curvature: np.ndarray, length_m: float) -> list[Section]:
    """Split a centre line into straights and curves by smoothed curvature.

    Used for point-file tracks, which carry no section names. Runs shorter than 40 m merge
    into their neighbour; two opposite curves within 120 m form a chicane.
    """
    n = len(s)
    ds = length_m / n
    k = max(1, int(25.0 / ds))
    kernel = np.ones(2 * k + 1) / (2 * k + 1)
    smooth = np.convolve(np.concatenate([curvature[-k:], curvature, curvature[:k]]), kernel, "valid")
    sign = np.where(smooth > 1 / 600, 1, np.where(smooth < -1 / 600, -1, 0))
    # Runs of constant sign, rotated so the first run starts at a change.
    change = np.flatnonzero(sign != np.roll(sign, 1))
    if len(change) == 0:
        return [Section("all", "curve" if sign[0] else "straight", 0.0, length_m)]
    runs = []
    for a, b in zip(change, np.roll(change, -1)):
        span = (b - a) % n or n
        runs.append([int(a), int(span), int(sign[a])])
    # Merge short runs into the previous run.
    merged: list[list[int]] = []
    for r in runs:
        if merged and r[1] * ds < 40.0:
            merged[-1][1] += r[1]
        else:
            merged.append(r)
    if len(merged) > 1 and merged[0][1] * ds < 40.0:
        merged[-1][1] += merged[0][1]
        merged.pop(0)
    sections: list[Section] = []
    i = 0
    n_curve = n_straight = 0
    while i < len(merged):
        a, span, sg = merged[i]
        kind = "straight" if sg == 0 else "curve"
        if (
            sg != 0
            and i + 1 < len(merged)
            and merged[i + 1][2] == -sg
            and (span + merged[i + 1][1]) * ds < 240.0
        ):
            span += merged[i + 1][1]
            kind = "chicane"
            i += 1
        if kind == "straight":
            n_straight += 1
            name = f"straight_{n_straight}"
        else:
            n_curve += 1
            name = f"{'chicane' if kind == 'chicane' else 'turn'}_{n_curve}"
        s0 = a * ds
        sections.append(Section(name, kind, s0, ((a + span) % n) * ds))
        i += 1
    return sections
