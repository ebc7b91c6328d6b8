"""Lap telemetry plots: speed against distance for the driver, the teacher and the reference lap,
and the driver's gap in time to each (``sophy laps``; sophy/selection/laps.py)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

COLOURS = {"driver": "tab:blue", "teacher": "tab:orange", "reference": "0.45"}


def lap_telemetry(laps: dict, gaps: dict[str, np.ndarray], stations: np.ndarray, sections: list, path: Path,
                  title: str = "") -> Path:
    """``laps``: name -> trace with ``s`` (m), ``speed`` (m/s) and ``lap_s``; ``gaps``: the
    driver's gap to each other lap at ``stations`` (s, < 0: ahead); ``sections``: (name, start_m)."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(11, 6.5), sharex=True, gridspec_kw={"height_ratios": [3, 2]})
    for name, lap in laps.items():
        lap_s = f"{lap.lap_s:.2f} s" if np.isfinite(lap.lap_s) else "no lap"
        top.plot(lap.s, np.asarray(lap.speed) * 3.6, color=COLOURS.get(name), lw=1.2 if name != "reference" else 1.0,
                 ls="-" if name != "reference" else "--", label=f"{name} ({lap_s})")
    for name, gap in gaps.items():
        bottom.plot(stations, gap, color=COLOURS.get(name), label=f"driver - {name}")
    for ax in (top, bottom):
        for _, start in sections:
            ax.axvline(start, color="0.85", lw=0.6, zorder=0)
    for name, start in sections:
        top.text(start, top.get_ylim()[1], f" {name}", fontsize=6, rotation=90, va="top", color="0.4")
    bottom.axhline(0.0, color="0.3", lw=0.6)
    top.set_ylabel("speed (km/h)")
    bottom.set_ylabel("gap (s; < 0 ahead)")
    bottom.set_xlabel("distance (m)")
    top.legend(loc="lower right", fontsize=8)
    bottom.legend(loc="best", fontsize=8)
    top.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
