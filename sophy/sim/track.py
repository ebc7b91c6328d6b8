"""Tracks: a closed centre line with widths, elevation, banking, walls and named sections.

A track is data. It is built either from YAML segments (straights and arcs joined by smooth
curvature transitions) or from a closed-loop CSV of ``x_m,y_m,w_tr_right_m,w_tr_left_m`` rows,
the format of open track databases. Either way it is resampled to a uniform spacing ``ds_m``
and stored as flat arrays indexed by centre-line point.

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
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from sophy.core.errors import TrackError
from sophy.core.paths import CONF_DIR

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

    @property
    def span_m(self) -> float:
        return self.s_end - self.s_start


@dataclasses.dataclass
class Projection:
    """Where a batch of positions lies relative to the centre line."""

    s: np.ndarray  # arc length of the nearest centre-line point (m)
    n: np.ndarray  # signed lateral offset, + left (m)
    heading: np.ndarray  # centre-line heading at s (rad)
    index: np.ndarray  # nearest centre-line point (int64), a hint for the next call
    section: np.ndarray  # section index (int64)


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
        ai_pace: float = 0.9,
        default_reward: str = "maggiore",
        default_scenarios: str = "time_trial",
    ):
        n = len(x)
        if n < 16:
            raise TrackError(f"track {name!r}: needs at least 16 centre-line points, got {n}")
        self.name = name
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
        self.grass_grip = float(grass_grip)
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
        self.default_car = default_car
        self.default_reward = default_reward
        self.default_scenarios = default_scenarios
        self.stated_length_m = stated_length_m
        self.description = description
        self.masks = dict(masks or {})
        self.ai_pace = float(ai_pace)
        if not sections:
            sections = auto_sections(self.s, self.curvature, self.length_m)
        self.sections = sections
        self.section_id = np.zeros(n, np.int64)
        for i, sec in enumerate(sections):
            if sec.kind not in SECTION_KINDS:
                raise TrackError(
                    f"track {name!r}: section {sec.name!r} has kind {sec.kind!r}; "
                    f"expected one of {SECTION_KINDS}"
                )
            self.section_id[sec.contains(self.s, self.length_m)] = i
        self.section_kind_id = np.array(
            [SECTION_KINDS.index(sec.kind) for sec in sections], np.int64
        )
        # Search window for the local projection: generous for one 1/60 s frame at 150 m/s
        # (2.5 m); a car that moved further is caught by the edge test and searched globally.
        self._window = int(np.clip(np.ceil(5.0 / self.ds_m), 3, 64))
        self._offsets = np.arange(-self._window, self._window + 1)
        self._xy = np.stack([self.x, self.y], axis=1)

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

    def interp(self, field: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Periodic linear interpolation of a per-point field at arc lengths ``s`` (any shape)."""
        u = np.mod(s, self.length_m) / self.ds_m
        i0 = np.floor(u).astype(np.int64)
        w = u - i0
        i0 %= self.n_points
        i1 = i0 + 1
        i1[i1 == self.n_points] = 0
        return field[i0] * (1.0 - w) + field[i1] * w

    def interp_angle(self, field: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Periodic interpolation of a per-point angle field (radians), across the +-pi seam."""
        u = np.mod(s, self.length_m) / self.ds_m
        i0 = np.floor(u).astype(np.int64)
        w = u - i0
        i0 %= self.n_points
        i1 = i0 + 1
        i1[i1 == self.n_points] = 0
        d = np.mod(field[i1] - field[i0] + np.pi, 2 * np.pi) - np.pi
        return field[i0] + w * d

    def interp_heading(self, s: np.ndarray) -> np.ndarray:
        return self.interp_angle(self.heading, s)

    def position(self, s: np.ndarray, n: np.ndarray | float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """World (x, y) of the point at arc length ``s`` and lateral offset ``n``."""
        psi = self.interp_heading(s)
        x = self.interp(self.x, s) - np.sin(psi) * n
        y = self.interp(self.y, s) + np.cos(psi) * n
        return x, y

    # ------------------------------------------------------------------ projection
    def project(self, xy: np.ndarray, hint: np.ndarray | None = None) -> Projection:
        """Project positions ``xy[..., 2]`` onto the centre line.

        With ``hint`` (the last nearest index per position) the search is local: a window of
        ``±window`` points around the hint. A position whose best match lies on the window
        edge, or far from the centre line, falls back to a global search.
        """
        shape = xy.shape[:-1]
        p = xy.reshape(-1, 2)
        m = p.shape[0]
        if hint is None:
            idx = self._global_nearest(p)
        else:
            h = np.asarray(hint, np.int64).reshape(-1)
            cand = (h[:, None] + self._offsets[None, :]) % self.n_points
            d2 = (self.x[cand] - p[:, :1]) ** 2 + (self.y[cand] - p[:, 1:]) ** 2
            k = np.argmin(d2, axis=1)
            idx = cand[np.arange(m), k]
            best = d2[np.arange(m), k]
            lost = (k == 0) | (k == len(self._offsets) - 1)
            lost |= best > (self.wall_left[idx] + self.wall_right[idx] + 20.0) ** 2
            if lost.any():
                idx[lost] = self._global_nearest(p[lost])
        d = p - self._xy[idx]
        t = self.tangent[idx]
        along = d[:, 0] * t[:, 0] + d[:, 1] * t[:, 1]
        lat = -d[:, 0] * t[:, 1] + d[:, 1] * t[:, 0]
        # Curvature correction: on an arc, the along-track offset at lateral n maps to
        # ``along / (1 - kappa n)`` of centre-line arc length.
        denom = np.clip(1.0 - self.curvature[idx] * lat, 0.2, None)
        s = np.mod(self.s[idx] + along / denom, self.length_m)
        heading = self.heading[idx] + self.curvature[idx] * along / denom
        return Projection(
            s=s.reshape(shape),
            n=lat.reshape(shape),
            heading=heading.reshape(shape),
            index=idx.reshape(shape),
            section=self.section_id[idx].reshape(shape),
        )

    def _global_nearest(self, p: np.ndarray) -> np.ndarray:
        out = np.empty(len(p), np.int64)
        for start in range(0, len(p), 256):  # chunks bound the memory of the distance matrix
            q = p[start : start + 256]
            d2 = (q[:, :1] - self.x[None, :]) ** 2 + (q[:, 1:] - self.y[None, :]) ** 2
            out[start : start + 256] = np.argmin(d2, axis=1)
        return out

    # ------------------------------------------------------------------ helpers
    def edges(self) -> tuple[np.ndarray, np.ndarray]:
        """Left and right edge polylines, each ``[n_points, 2]``."""
        c = self._xy
        return c + self.normal * self.width_left[:, None], c - self.normal * self.width_right[:, None]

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
        xy = self._xy[idx]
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


# ---------------------------------------------------------------------- YAML build
def _smooth_periodic(v: np.ndarray, width: int) -> np.ndarray:
    if width <= 1:
        return v
    kernel = np.ones(width) / width
    pad = width
    ext = np.concatenate([v[-pad:], v, v[:pad]])
    return np.convolve(ext, kernel, "same")[pad:-pad]


def build_from_segments(spec: dict[str, Any], name: str) -> Track:
    """Build a track from a YAML spec of segments.

    ``segments`` is a list of ``{straight: L}`` or ``{arc: {radius: R, angle: deg}}`` entries
    (angle > 0 turns left). An entry may carry ``section: NAME`` and ``kind:`` to open a named
    section, and ``width``, ``wall`` and ``bank`` (degrees) overrides. Curvature is smoothed over
    ``transition_m`` so that arcs join through clothoid-like transitions. The total turning is
    corrected to exactly one turn and the small closing gap is spread along the lap.
    """
    segs = spec.get("segments")
    if not isinstance(segs, list) or not segs:
        raise TrackError(f"track {name!r}: 'segments' must be a non-empty list")
    ds = float(spec.get("ds_m", 1.0))
    default_width = float(spec.get("width_m", 12.0))
    default_wall = float(spec.get("wall_offset_m", 4.0))
    pieces = []  # (length, curvature, width_l, width_r, wall, bank_rad, section, kind)
    section_starts: list[tuple[int, str, str]] = []
    for i, seg in enumerate(segs):
        if not isinstance(seg, dict):
            raise TrackError(f"track {name!r}: segment {i} must be a mapping, got {seg!r}")
        try:
            if "straight" in seg:
                length = float(seg["straight"])
                kappa = 0.0
                natural = "straight"
            elif "arc" in seg:
                arc = seg["arc"]
                radius = float(arc["radius"])
                angle = np.deg2rad(float(arc["angle"]))
                if radius <= 0:
                    raise TrackError(f"track {name!r}: segment {i} radius must be positive")
                length = abs(angle) * radius
                kappa = np.sign(angle) / radius
                natural = "curve"
            else:
                raise TrackError(f"track {name!r}: segment {i} needs 'straight' or 'arc': {seg!r}")
            width = seg.get("width", default_width)
            wl = float(seg.get("width_left", float(width) / 2))
            wr = float(seg.get("width_right", float(width) / 2))
            wall = float(seg.get("wall", default_wall))
            bank = np.deg2rad(float(seg.get("bank", 0.0)))
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, TrackError):
                raise
            raise TrackError(f"track {name!r}: segment {i} is malformed ({exc}): {seg!r}") from None
        if length <= 0:
            raise TrackError(f"track {name!r}: segment {i} has non-positive length")
        if "section" in seg or i == 0:
            kind = seg.get("kind", natural)
            section_starts.append((len(pieces), str(seg.get("section", f"section_{i}")), kind))
        pieces.append((length, kappa, wl, wr, wall, bank))
    lengths = np.array([p[0] for p in pieces])
    total = lengths.sum()
    n = int(round(total / ds))
    s = (np.arange(n) + 0.5) * (total / n)
    piece_of = np.searchsorted(np.cumsum(lengths), s, side="right").clip(0, len(pieces) - 1)
    table = np.array([p[1:] for p in pieces])
    kappa = table[piece_of, 0]
    trans = int(round(float(spec.get("transition_m", 30.0)) / (total / n)))
    kappa = _smooth_periodic(kappa, trans)
    # Close the heading: total turning must be exactly +-2*pi. Correct curved parts only.
    turning = kappa.sum() * (total / n)
    target = 2 * np.pi * np.sign(turning)
    weight = np.abs(kappa)
    kappa = kappa + (target - turning) * weight / (weight.sum() * (total / n))
    heading = np.cumsum(kappa) * (total / n)
    heading = heading - kappa * (total / n) / 2 + float(np.deg2rad(spec.get("start_heading_deg", 0.0)))
    x = np.cumsum(np.cos(heading)) * (total / n)
    y = np.cumsum(np.sin(heading)) * (total / n)
    x = np.concatenate([[0.0], x[:-1]])
    y = np.concatenate([[0.0], y[:-1]])
    gap_x = x[-1] + np.cos(heading[-1]) * total / n - x[0]
    gap_y = y[-1] + np.sin(heading[-1]) * total / n - y[0]
    closure = float(np.hypot(gap_x, gap_y))
    max_gap = float(spec.get("max_closure_gap_m", 0.03 * total))
    if closure > max_gap:
        raise TrackError(
            f"track {name!r}: segments do not close (gap {closure:.0f} m > {max_gap:.0f} m); "
            "adjust the straights"
        )
    frac = np.arange(n) / n
    x = x - gap_x * frac
    y = y - gap_y * frac
    smooth_w = max(1, int(round(10.0 / (total / n))))
    wl = _smooth_periodic(table[piece_of, 1], smooth_w)
    wr = _smooth_periodic(table[piece_of, 2], smooth_w)
    wall = table[piece_of, 3]
    bank = _smooth_periodic(table[piece_of, 4], trans)
    z = _elevation(spec.get("elevation"), frac, name)
    sections = []
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    # Rescale section boundaries to the resampled, gap-corrected length.
    actual = float(np.hypot(np.diff(np.append(x, x[0])), np.diff(np.append(y, y[0]))).sum())
    scale = actual / total
    for j, (piece, sec_name, kind) in enumerate(section_starts):
        end_piece = section_starts[j + 1][0] if j + 1 < len(section_starts) else len(pieces)
        sections.append(Section(sec_name, kind, cum[piece] * scale, cum[end_piece] * scale % actual))
    return Track(
        name,
        x,
        y,
        wl,
        wr,
        z=z,
        bank=bank,
        wall_offset=wall,
        sections=sections,
        kerb_m=float(spec.get("kerb_m", 1.0)),
        grass_grip=float(spec.get("grass_grip", 0.6)),
        default_car=str(spec.get("car", "gt3")),
        stated_length_m=spec.get("stated_length_m"),
        description=str(spec.get("description", "")),
        masks=spec.get("masks"),
        ai_pace=float(spec.get("ai_pace", 0.9)),
        default_reward=str(spec.get("reward", "maggiore")),
        default_scenarios=str(spec.get("scenarios", "time_trial")),
    )


def _elevation(knots: Any, frac: np.ndarray, name: str) -> np.ndarray:
    """Periodic elevation profile from ``[[lap_fraction, z_m], ...]`` knots, cosine-eased."""
    if not knots:
        return np.zeros_like(frac)
    try:
        k = np.array(sorted((float(a), float(b)) for a, b in knots))
    except (TypeError, ValueError):
        raise TrackError(f"track {name!r}: elevation must be a list of [lap_fraction, z_m]") from None
    xs = np.concatenate([k[:, 0], [k[0, 0] + 1.0]])
    zs = np.concatenate([k[:, 1], [k[0, 1]]])
    f = np.mod(frac - xs[0], 1.0) + xs[0]
    j = np.searchsorted(xs, f, side="right") - 1
    j = j.clip(0, len(xs) - 2)
    t = (f - xs[j]) / (xs[j + 1] - xs[j])
    ease = 0.5 - 0.5 * np.cos(np.pi * t)
    return zs[j] + (zs[j + 1] - zs[j]) * ease


# ---------------------------------------------------------------------- CSV import
#: A CSV centre line whose ends are further apart than this many track widths is open, not a loop.
OPEN_GAP_WIDTHS = 3


def load_csv(path: str | Path, name: str | None = None, ds_m: float = 2.0, **kwargs: Any) -> Track:
    """Load a closed-loop ``x_m,y_m,w_tr_right_m,w_tr_left_m`` CSV (``#`` lines are comments).

    A sidecar ``X.yaml`` next to ``X.csv`` (see :data:`SIDECAR_KEYS`) names sections, sets
    widths, walls and kerbs, and gives an elevation profile; keyword arguments that are not None
    override it.
    """
    path = Path(path)
    name = name or path.stem.lower()
    if not path.is_file():
        raise TrackError(f"track file {str(path)!r} not found")
    rows = []
    for lineno, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split(",")
        if len(parts) < 4:
            raise TrackError(f"{path.name}:{lineno}: expected x_m,y_m,w_tr_right_m,w_tr_left_m")
        try:
            rows.append([float(v) for v in parts[:4]])
        except ValueError:
            raise TrackError(f"{path.name}:{lineno}: non-numeric value in {line!r}") from None
    if len(rows) < 16:
        raise TrackError(f"{path.name}: needs at least 16 rows, got {len(rows)}")
    a = np.array(rows)
    if not np.all(np.isfinite(a)) or np.any(a[:, 2:] <= 0):
        raise TrackError(f"{path.name}: widths must be positive and values finite")
    # Drop a repeated closing point, then resample uniformly along the closed polyline.
    if np.hypot(*(a[-1, :2] - a[0, :2])) < 1e-3:
        a = a[:-1]
    gap = float(np.hypot(*(a[-1, :2] - a[0, :2])))
    width = float(np.median(a[:, 2] + a[:, 3]))
    if gap > OPEN_GAP_WIDTHS * width:
        raise TrackError(f"{path.name}: the centre line is open: its ends are {gap:.0f} m apart, more than "
                         f"{OPEN_GAP_WIDTHS} track widths ({OPEN_GAP_WIDTHS * width:.0f} m); a track is a closed loop")
    seg = np.hypot(*np.diff(np.vstack([a[:, :2], a[:1, :2]]), axis=0).T)
    if np.any(seg < 1e-6):
        keep = np.concatenate([[True], seg[:-1] >= 1e-6])
        a = a[keep]
        seg = np.hypot(*np.diff(np.vstack([a[:, :2], a[:1, :2]]), axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    total = cum[-1]
    n = max(16, int(round(total / ds_m)))
    u = np.arange(n) * total / n
    closed = np.vstack([a, a[:1]])
    cols = [np.interp(u, cum, closed[:, j]) for j in range(4)]
    # Light smoothing removes the kinks of hand-digitised centre lines.
    w = max(1, int(round(6.0 / (total / n))))
    x, y = _smooth_periodic(cols[0], w), _smooth_periodic(cols[1], w)
    side = {**read_sidecar(path), **{k: v for k, v in kwargs.items() if v is not None}}
    wl, wr = cols[3], cols[2]
    if side.get("width_m") is not None:
        wl = wr = np.full(n, float(side["width_m"]) / 2)
    wl = np.full(n, float(side["width_left_m"])) if side.get("width_left_m") is not None else wl
    wr = np.full(n, float(side["width_right_m"])) if side.get("width_right_m") is not None else wr
    track = Track(
        name, x, y, wl, wr,
        z=_elevation(side.get("elevation"), u / total, name),
        wall_offset=float(side.get("wall_offset_m", 4.0)), kerb_m=float(side.get("kerb_m", 1.0)),
        grass_grip=float(side.get("grass_grip", 0.6)), default_car=str(side.get("car", "gt3")),
        description=str(side.get("description", f"centre line from {path.name}")),
        ai_pace=float(side.get("ai_pace", 0.9)),
    )
    sections = _sidecar_sections(track, side, path.name)
    if sections is not None:
        track = Track(
            name, x, y, wl, wr, z=track.z, wall_offset=track.wall_left - track.width_left, kerb_m=track.kerb_m,
            grass_grip=track.grass_grip, default_car=track.default_car, description=track.description,
            ai_pace=track.ai_pace, sections=sections,
        )
    return track


#: What a CSV's sidecar YAML may set (all optional).
SIDECAR_KEYS = {
    "description": "a line of text",
    "sections": "[{name, start_m, kind}] in lap order, each running to the next (kind: straight|curve|chicane, default from curvature)",
    "names": "{auto_name: name}: rename automatic sections (turn_3: eau_rouge)",
    "width_m": "total width (m), both sides alike", "width_left_m": "m", "width_right_m": "m",
    "wall_offset_m": "walls this far beyond the tarmac edge (m)", "kerb_m": "kerb width (m)",
    "elevation": "[[lap_fraction, z_m], ...]", "ai_pace": "the built-in AI's share of the reference speed",
    "grass_grip": "grip share off the tarmac", "car": "default car",
}


def read_sidecar(csv_path: Path) -> dict[str, Any]:
    """The sidecar ``X.yaml`` of ``X.csv``, checked ({} when there is none)."""
    side = csv_path.with_suffix(".yaml")
    if not side.is_file():
        return {}
    spec = _read_yaml(side)
    unknown = sorted(set(spec) - set(SIDECAR_KEYS))
    if unknown:
        raise TrackError(f"{side.name}: unknown key(s) {', '.join(unknown)}; known: {', '.join(SIDECAR_KEYS)}")
    return spec


def _sidecar_sections(track: Track, side: dict[str, Any], where: str) -> list[Section] | None:
    """Sections from the sidecar: explicit starts, or renamed automatic ones (None: keep)."""
    if side.get("sections"):
        rows = side["sections"]
        try:
            starts = [(float(r["start_m"]) % track.length_m, str(r["name"]), r.get("kind")) for r in rows]
        except (KeyError, TypeError, ValueError):
            raise TrackError(f"{where}: sidecar sections must be a list of {{name, start_m, kind}}") from None
        if [a for a, _, _ in starts] != sorted(a for a, _, _ in starts):
            raise TrackError(f"{where}: sidecar sections must be in lap order (rising start_m)")
        out = []
        for i, (a, sec_name, kind) in enumerate(starts):
            b = starts[(i + 1) % len(starts)][0]
            if kind is None:
                probe = Section(sec_name, "curve", a, b).contains(track.s, track.length_m)
                kind = "straight" if np.abs(track.curvature[probe]).mean() < 1 / 600 else "curve"
            out.append(Section(sec_name, str(kind), a, b))
        return out
    if side.get("names"):
        names = {str(k): str(v) for k, v in dict(side["names"]).items()}
        missing = sorted(set(names) - set(track.section_names()))
        if missing:
            raise TrackError(f"{where}: sidecar names sections the track does not have: {', '.join(missing)}")
        return [dataclasses.replace(sec, name=names.get(sec.name, sec.name)) for sec in track.sections]
    return None





# ---------------------------------------------------------------------- registry
#: Track configs that are templates to fill in, not tracks (``csv``: track=<file>.csv).
TEMPLATES = ("csv",)


def track_names() -> list[str]:
    return sorted(p.stem for p in (CONF_DIR / "track").glob("*.yaml") if p.stem not in TEMPLATES)


_CACHE: dict[str, Track] = {}


def load_track_spec(name: str) -> dict[str, Any]:
    path = CONF_DIR / "track" / f"{name}.yaml"
    if not path.is_file():
        raise TrackError(f"unknown track {name!r}; known tracks: {', '.join(track_names())}")
    return _read_yaml(path)


def _read_yaml(path: Path) -> dict[str, Any]:
    try:
        spec = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        first = str(exc).splitlines()[0] if str(exc) else "parse error"
        raise TrackError(f"{path.name}: malformed YAML ({first})") from None
    if not isinstance(spec, dict):
        raise TrackError(f"{path.name}: expected a mapping at the top level")
    return spec


def build_track(spec: dict[str, Any], name: str | None = None) -> Track:
    """Build from a config mapping: ``geometry.segments`` or ``geometry.csv``."""
    name = str(spec.get("name", name or "track"))
    geom = spec.get("geometry", spec)
    if not isinstance(geom, dict):
        raise TrackError(f"track {name!r}: 'geometry' must be a mapping")
    merged = {**{k: v for k, v in spec.items() if k != "geometry"}, **geom}
    if "csv" in geom:
        csv = Path(str(geom["csv"]))
        if not csv.is_absolute():
            csv = CONF_DIR / "track" / csv
        keys = ("description", "kerb_m", "wall_offset_m", "width_m", "width_left_m", "width_right_m",
                "elevation", "ai_pace", "grass_grip")
        return load_csv(csv, name=name, car=spec.get("car"), **{k: geom.get(k) for k in keys})
    return build_from_segments(merged, name)


def get_track(name_or_path: str) -> Track:
    """A track by config name (``conf/track/NAME.yaml``), or from a ``.csv``/``.yaml`` path."""
    key = str(name_or_path)
    if key in _CACHE:
        return _CACHE[key]
    path = Path(key)
    if path.suffix.lower() == ".csv":
        track = load_csv(path)
    elif path.suffix.lower() in (".yaml", ".yml"):
        if not path.is_file():
            raise TrackError(f"track file {key!r} not found")
        track = build_track(_read_yaml(path), path.stem)
    else:
        track = build_track(load_track_spec(key), key)
    _CACHE[key] = track
    return track
