"""Track maps: the circuit with its racing line coloured by the reference speed."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sophy.sim.reference import ReferenceLap, slowest_corners
from sophy.sim.track import Track


INSET_HALF_M = 90.0  # half the side of a corner inset (m)


def plot_track_map(track: Track, ref: ReferenceLap, path: Path) -> Path:
    """Write a PNG map: edges, walls, section labels, crossings and the racing line coloured by
    km/h, with zoomed insets of the three slowest corners so the line can be judged by eye."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(13, 9), dpi=110)
    grid = fig.add_gridspec(3, 2, width_ratios=[2.4, 1.0])
    ax = fig.add_subplot(grid[:, 0])
    lc = _draw(ax, track, ref)
    cb = fig.colorbar(lc, ax=ax, shrink=0.6, orientation="horizontal", pad=0.08)
    cb.set_label("reference speed (km/h)")
    for sec in track.sections:
        mid = sec.s_start + (((sec.s_end - sec.s_start) % track.length_m) / 2)
        x, y = track.position(np.array([mid]), np.array([0.0]))
        ax.annotate(sec.name, (x[0], y[0]), fontsize=6, color="0.2", ha="center")
    sx, sy = track.position(np.array([0.0]), np.array([0.0]))
    ax.plot(sx, sy, marker="s", color="green", ms=7, ls="none", label="start/finish")
    for k, (a, _) in enumerate(track.crossings()):
        cx, cy = track.position(np.array([a]), np.array([0.0]))
        ax.plot(cx, cy, marker="X", color="black", ms=9, ls="none", label="crossing (bridge)" if k == 0 else None)
    for k, s in enumerate(slowest_corners(track, ref)):
        px, py = track.position(np.array([s]), ref.offset[[int(s / track.ds_m) % track.n_points]])
        ax.annotate(str(k + 1), (px[0], py[0]), fontsize=10, color="crimson", weight="bold")
        inset = fig.add_subplot(grid[k, 1])
        _draw(inset, track, ref, lw=2.0, edge_lw=1.2)
        inset.plot(px, py, marker="o", color="crimson", ms=5)
        inset.set_xlim(px[0] - INSET_HALF_M, px[0] + INSET_HALF_M)
        inset.set_ylim(py[0] - INSET_HALF_M, py[0] + INSET_HALF_M)
        sec = track.sections[track.section_id[int(s / track.ds_m) % track.n_points]].name
        inset.set_title(f"{k + 1}: {sec}, {ref.speed[int(s / track.ds_m) % track.n_points] * 3.6:.0f} km/h", fontsize=8)
        inset.set_xticks([])
        inset.set_yticks([])
    ax.set_aspect("equal")
    ax.set_title(
        f"{track.name}: {track.length_m / 1000:.2f} km, {ref.car} reference lap {ref.lap_time_s:.2f} s"
    )
    ax.legend(loc="lower right", fontsize=7)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path


def _draw(ax, track: Track, ref: ReferenceLap, lw: float = 2.0, edge_lw: float = 0.8):
    """Edges, kerbs, walls and the racing line coloured by speed, on one axis."""
    from matplotlib.collections import LineCollection

    left, right = track.edges()
    for edge in (left, right):
        closed = np.vstack([edge, edge[:1]])
        ax.plot(closed[:, 0], closed[:, 1], color="0.35", lw=edge_lw)
    c = np.stack([track.x, track.y], 1)
    kl = c + track.normal * (track.width_left + track.kerb_m)[:, None]
    kr = c - track.normal * (track.width_right + track.kerb_m)[:, None]
    for kerb in (kl, kr):
        closed = np.vstack([kerb, kerb[:1]])
        ax.plot(closed[:, 0], closed[:, 1], color="indianred", lw=0.5, ls="--")
    wl = c + track.normal * track.wall_left[:, None]
    wr = c - track.normal * track.wall_right[:, None]
    for wall in (wl, wr):
        closed = np.vstack([wall, wall[:1]])
        ax.plot(closed[:, 0], closed[:, 1], color="0.75", lw=0.5, ls=":")
    px = track.x + track.normal[:, 0] * ref.offset
    py = track.y + track.normal[:, 1] * ref.offset
    pts = np.stack([px, py], 1)
    segs = np.stack([pts, np.roll(pts, -1, 0)], 1)
    lc = LineCollection(segs, cmap="plasma", linewidths=lw)
    lc.set_array(ref.speed * 3.6)
    ax.add_collection(lc)
    ax.set_aspect("equal")
    return lc
