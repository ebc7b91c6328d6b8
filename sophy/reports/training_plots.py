"""Training plots: the learning curve, and the replay contents by course position (Ext. Fig. 1e)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def learning_curve(evals: list[dict], reference_lap_s: float, path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(7, 4))
    pts = [(e["minutes"], e["best_lap_s"]) for e in evals if np.isfinite(e.get("best_lap_s", np.nan))]
    if pts:
        m, lap = zip(*pts)
        ax.plot(m, lap, "o-", label="eval best lap")
        ax.plot(m, np.minimum.accumulate(lap), "-", color="0.4", label="best so far")
    ax.axhline(reference_lap_s, color="tab:red", ls="--", label=f"reference lap {reference_lap_s:.1f} s")
    ax.set_xlabel("minutes")
    ax.set_ylabel("lap time (s)")
    ax.set_title("learning curve")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def replay_by_position(hist: dict[str, np.ndarray], path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(8, 4))
    bottom = None
    for name, counts in hist.items():
        x = (np.arange(len(counts)) + 0.5) / len(counts)
        ax.bar(x, counts, width=1.0 / len(counts), bottom=bottom, label=name)
        bottom = counts if bottom is None else bottom + counts
    ax.set_xlabel("course position (lap fraction)")
    ax.set_ylabel("transitions")
    ax.set_title("replay contents by course position, stacked by scenario")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def competence_curves(runs: dict[str, dict[str, np.ndarray]], path: Path, goal_ratio: float | None = None) -> Path:
    """Runs overlaid, one colour each: per eval the best clean lap / reference (markers; faint,
    the best so far) above the off-course seconds per eval car. ``runs[label]`` holds the arrays
    ``minutes``, ``ratio`` (NaN for an eval without a clean lap) and ``off_course_s``."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for label, run in runs.items():
        ratio = np.asarray(run["ratio"], float)
        best = np.fmin.accumulate(np.where(np.isfinite(ratio), ratio, np.inf))
        line, = top.plot(run["minutes"], ratio, "o-", ms=3, label=label)
        top.plot(run["minutes"], np.where(np.isfinite(best), best, np.nan), "-", color=line.get_color(), alpha=0.4)
        bottom.plot(run["minutes"], run["off_course_s"], "o-", ms=3, color=line.get_color())
    top.axhline(1.0, color="tab:red", ls="--", lw=1, label="reference lap")
    if goal_ratio is not None:
        top.axhline(goal_ratio, color="tab:green", ls=":", lw=1, label=f"goal {goal_ratio:g}x")
    top.set_ylabel("best clean lap / reference (faint: best so far)")
    top.legend(fontsize=7)
    bottom.set_yscale("symlog", linthresh=1.0)
    bottom.set_ylim(bottom=0.0)
    bottom.set_ylabel("off-course s per eval car")
    bottom.set_xlabel("minutes")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
