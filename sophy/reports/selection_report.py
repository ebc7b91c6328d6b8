"""Selection plots: the Pareto scatter, the n-athlon heat map, the tournament cross table, the gap
to the leader over the final race (like Fig. 3a-c) and passes per track section (like Fig. 3e)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def pareto_scatter(table: pd.DataFrame, path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(6, 4))
    lap = table["best_lap_s"].fillna(table["best_lap_s"].max() if table["best_lap_s"].notna().any() else 0.0)
    front = table["pareto"].to_numpy(bool)
    sizes = 30 + 20 * table["collisions"].to_numpy(float)
    ax.scatter(lap[~front], table["off_course_s"][~front], s=sizes[~front], c="0.6", label="dominated")
    ax.scatter(lap[front], table["off_course_s"][front], s=sizes[front], c="tab:red", label="Pareto frontier")
    order = np.argsort(lap[front].to_numpy())
    ax.plot(lap[front].to_numpy()[order], table["off_course_s"][front].to_numpy()[order], "r--", lw=1)
    for x, y, name in zip(lap, table["off_course_s"], table["candidate"]):
        ax.annotate(name, (x, y), fontsize=6)
    ax.set_xlabel("best lap (s; no lap drawn at the worst)")
    ax.set_ylabel("off-course time (s)")
    ax.set_title("single-race filter (marker size: collisions)")
    ax.legend(fontsize=7)
    return _save(fig, path)


def nathlon_heatmap(table: pd.DataFrame, tests: list[str], path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(1.2 * len(tests) + 3, 0.4 * len(table) + 1.5))
    data = table[tests].to_numpy(float) if tests else np.zeros((len(table), 0))
    norm = (data - np.nanmin(data, 0)) / np.maximum(np.nanmax(data, 0) - np.nanmin(data, 0), 1e-9) if data.size else data
    ax.imshow(norm, cmap="viridis", aspect="auto")
    ax.set_xticks(range(len(tests)), tests, rotation=30, fontsize=7)
    ax.set_yticks(range(len(table)), [f"{r}. {c}" for r, c in zip(table["rank"], table["candidate"])], fontsize=7)
    for i in range(data.shape[0]):
        for j in range(data.shape[1]):
            ax.text(j, i, f"{data[i, j]:.2f}", ha="center", va="center", fontsize=6, color="w")
    ax.set_title("n-athlon scores (colour: per-test normalised)")
    return _save(fig, path)


def cross_table(cross: pd.DataFrame, path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(0.8 * len(cross) + 2.5, 0.6 * len(cross) + 1.5))
    ax.imshow(cross.to_numpy(float), cmap="Blues")
    ax.set_xticks(range(len(cross)), cross.columns, rotation=30, fontsize=7)
    ax.set_yticks(range(len(cross)), cross.index, fontsize=7)
    for i in range(len(cross)):
        for j in range(len(cross)):
            ax.text(j, i, str(cross.iat[i, j]), ha="center", va="center", fontsize=7)
    ax.set_title("round robin: points of row against column")
    return _save(fig, path)


def gap_to_leader(gap_s: np.ndarray, labels: list[str], path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(7, 4))
    t = np.arange(len(gap_s)) * 0.1
    for k, label in enumerate(labels):
        ax.plot(t, gap_s[:, k], lw=1, label=label)
    ax.invert_yaxis()
    ax.set_xlabel("race time (s)")
    ax.set_ylabel("gap to the leader (s)")
    ax.set_title("final race: gap to the leader")
    ax.legend(fontsize=6, ncol=2)
    return _save(fig, path)


def passes_by_section(passes: dict[str, int], path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.bar(range(len(passes)), list(passes.values()))
    ax.set_xticks(range(len(passes)), list(passes), rotation=60, fontsize=6)
    ax.set_ylabel("passes")
    ax.set_title("passes per track section over the tournament")
    return _save(fig, path)


def selection_plots(sel, tests: list[str], out_dir: Path, track) -> list[Path]:
    """Every plot of a selection (``sophy.selection.pipeline.Selection``) under ``out_dir``: the
    Pareto scatter and the n-athlon heatmap; with a round robin the cross table, the final race's
    gap to the leader and passes by section, its replay (``final_race.npz``) and GIF."""
    from sophy.reports.race_render import render_race
    from sophy.reports.race_video import save_replay

    paths = [pareto_scatter(sel.tables["filter"], out_dir / "pareto.png"),
             nathlon_heatmap(sel.ranked, tests, out_dir / "nathlon.png")]
    rr = sel.round_robin
    if rr is None:
        return paths
    last = rr["last_race"]
    labels = [f"{r.entry}@{r.grid}" for r in last.cars.itertuples()]
    paths += [cross_table(rr["cross"], out_dir / "cross_table.png"),
              gap_to_leader(last.gap_s, labels, out_dir / "gap_to_leader.png"),
              passes_by_section(rr["passes"], out_dir / "passes_by_section.png")]
    save_replay(out_dir / "final_race.npz", last.trace, labels, track.name)
    paths.append(render_race(track, last.trace, list(last.cars["entry"]), out_dir / "final_race.gif", "gif",
                             every=10, fps=5, gap_s=last.gap_s, title={"track": track.name, "laps": rr.get("laps")},
                             results=last.cars).path)
    return paths
