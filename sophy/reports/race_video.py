"""Race replays: the saved trace (npz) and a top-down GIF animation of it."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.animation import FuncAnimation, PillowWriter  # noqa: E402

from sophy.sim.track import Track  # noqa: E402


def save_replay(path: Path, trace: dict[str, np.ndarray], labels: list[str], track: str) -> Path:
    np.savez_compressed(path, **trace, labels=np.array(labels), track=np.array(track))
    return path


def race_gif(track: Track, trace: dict[str, np.ndarray], labels: list[str], path: Path,
             every: int = 5, fps: int = 10, follow_m: float | None = 250.0) -> Path:
    """One frame per ``every`` steps; the view follows the leader within ``follow_m`` metres."""
    x, y = trace["x"], trace["y"]
    left, right = track.edges()
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.plot(left[:, 0], left[:, 1], color="0.3", lw=0.8)
    ax.plot(right[:, 0], right[:, 1], color="0.3", lw=0.8)
    names = sorted(set(labels))
    colours = {n: plt.cm.tab10(i % 10) for i, n in enumerate(names)}
    dots = ax.scatter(x[0], y[0], s=25, c=[colours[n] for n in labels], zorder=3)
    for n in names:
        ax.plot([], [], "o", color=colours[n], label=n)
    ax.legend(fontsize=6, loc="upper right")
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    frames = range(0, len(x), every)

    def draw(t):
        dots.set_offsets(np.column_stack([x[t], y[t]]))
        if follow_m:
            cx, cy = float(np.median(x[t])), float(np.median(y[t]))
            ax.set_xlim(cx - follow_m, cx + follow_m)
            ax.set_ylim(cy - follow_m, cy + follow_m)
        ax.set_title(f"t = {t * 0.1:.1f} s", fontsize=8)
        return (dots,)

    FuncAnimation(fig, draw, frames=frames, blit=False).save(path, writer=PillowWriter(fps=fps))
    plt.close(fig)
    return path
