"""Track maps: the circuit with its racing line coloured by the reference speed."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sophy.sim.limit import ReferenceLap
from sophy.sim.track import Track


def plot_track_map(track: Track, ref: ReferenceLap, path: Path) -> Path:
    """Write a PNG map: edges, walls, section labels, the racing line coloured by km/h."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    left, right = track.edges()
    fig, ax = plt.subplots(figsize=(9, 8), dpi=110)
    for edge in (left, right):
        closed = np.vstack([edge, edge[:1]])
        ax.plot(closed[:, 0], closed[:, 1], color="0.35", lw=0.8)
    c = np.stack([track.x, track.y], 1)
    wl = c + track.normal * track.wall_left[:, None]
    wr = c - track.normal * track.wall_right[:, None]
    for wall in (wl, wr):
        closed = np.vstack([wall, wall[:1]])
        ax.plot(closed[:, 0], closed[:, 1], color="0.75", lw=0.5, ls=":")
    px = track.x + track.normal[:, 0] * ref.offset
    py = track.y + track.normal[:, 1] * ref.offset
    pts = np.stack([px, py], 1)
    segs = np.stack([pts, np.roll(pts, -1, 0)], 1)
    kph = ref.speed * 3.6
    lc = LineCollection(segs, cmap="plasma", linewidths=2.0)
    lc.set_array(kph)
    ax.add_collection(lc)
    cb = fig.colorbar(lc, ax=ax, shrink=0.7)
    cb.set_label("reference speed (km/h)")
    for sec in track.sections:
        mid = sec.s_start + (((sec.s_end - sec.s_start) % track.length_m) / 2)
        x, y = track.position(np.array([mid]), np.array([0.0]))
        ax.annotate(sec.name, (x[0], y[0]), fontsize=6, color="0.2", ha="center")
    sx, sy = track.position(np.array([0.0]), np.array([0.0]))
    ax.plot(sx, sy, marker="s", color="green", ms=7, label="start/finish")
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
