"""Tracks from YAML segments: straights and arcs, curvature transitions, a closed centre line."""

from __future__ import annotations

from typing import Any

import numpy as np

from sophy.core.errors import TrackError
from sophy.sim.track import Section, Track


def smooth_periodic(v: np.ndarray, width: int) -> np.ndarray:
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
    pieces, section_starts = _segment_pieces(spec, name)
    ds = float(spec.get("ds_m", 1.0))
    lengths = np.array([p[0] for p in pieces])
    total = lengths.sum()
    n = int(round(total / ds))
    s = (np.arange(n) + 0.5) * (total / n)
    piece_of = np.searchsorted(np.cumsum(lengths), s, side="right").clip(0, len(pieces) - 1)
    table = np.array([p[1:] for p in pieces])
    kappa = table[piece_of, 0]
    trans = int(round(float(spec.get("transition_m", 30.0)) / (total / n)))
    kappa = smooth_periodic(kappa, trans)
    x, y = _closed_centre_line(kappa, total / n, spec, name, total)
    frac = np.arange(n) / n
    smooth_w = max(1, int(round(10.0 / (total / n))))
    wl = smooth_periodic(table[piece_of, 1], smooth_w)
    wr = smooth_periodic(table[piece_of, 2], smooth_w)
    wall = table[piece_of, 3]
    bank = smooth_periodic(table[piece_of, 4], trans)
    z = elevation_profile(spec.get("elevation"), frac, name)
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
        ai_pace=float(spec.get("ai_pace", 0.88)),
        default_reward=str(spec.get("reward", "maggiore")),
        default_scenarios=str(spec.get("scenarios", "time_trial")),
    )


def _segment_pieces(spec: dict[str, Any], name: str) -> tuple[list[tuple], list[tuple[int, str, str]]]:
    """The segments as pieces ``(length, curvature, width_l, width_r, wall, bank_rad)`` and the
    sections they open, ``(first piece, name, kind)``; malformed entries are TrackErrors."""
    segs = spec.get("segments")
    if not isinstance(segs, list) or not segs:
        raise TrackError(f"track {name!r}: 'segments' must be a non-empty list")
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
    return pieces, section_starts


def _closed_centre_line(kappa: np.ndarray, step: float, spec: dict[str, Any], name: str,
                        total: float) -> tuple[np.ndarray, np.ndarray]:
    """x, y of the centre line from its curvature at points ``step`` apart: the total turning
    corrected to one turn (on the curved parts), then the closing gap, if small enough, spread
    along the lap."""
    # Close the heading: total turning must be exactly +-2*pi. Correct curved parts only.
    turning = kappa.sum() * step
    target = 2 * np.pi * np.sign(turning)
    weight = np.abs(kappa)
    kappa = kappa + (target - turning) * weight / (weight.sum() * step)
    heading = np.cumsum(kappa) * step
    heading = heading - kappa * step / 2 + float(np.deg2rad(spec.get("start_heading_deg", 0.0)))
    x = np.cumsum(np.cos(heading)) * step
    y = np.cumsum(np.sin(heading)) * step
    x = np.concatenate([[0.0], x[:-1]])
    y = np.concatenate([[0.0], y[:-1]])
    gap_x = x[-1] + np.cos(heading[-1]) * total / len(kappa) - x[0]
    gap_y = y[-1] + np.sin(heading[-1]) * total / len(kappa) - y[0]
    closure = float(np.hypot(gap_x, gap_y))
    max_gap = float(spec.get("max_closure_gap_m", 0.03 * total))
    if closure > max_gap:
        raise TrackError(
            f"track {name!r}: segments do not close (gap {closure:.0f} m > {max_gap:.0f} m); "
            "adjust the straights"
        )
    frac = np.arange(len(kappa)) / len(kappa)
    return x - gap_x * frac, y - gap_y * frac


def elevation_profile(knots: Any, frac: np.ndarray, name: str) -> np.ndarray:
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
