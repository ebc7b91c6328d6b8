"""Time to competence: ``sophy train experiment=time_trial`` on the CPU defaults, over seeds.

Usage::

    python bench/time_to_competence.py [minutes] [--seeds K] [--track NAME] [extra overrides...]

Runs the real command once per seed (``seed=0..K-1``), one after another, each in a fresh runs
folder under ``runs/bench/``, and reads each run's ``summary.json``. Per seed and as the median:

- ``first_clean_lap_min``: minutes to the first clean lap of an eval (``null``: none);
- ``ratio_at_10/20/30``: the best clean lap so far / the reference lap at that minute;
- ``consistency``: the mean share of eval cars with a clean lap, over the last 5 evals;
- ``updates_per_s``: learner updates per second between the first and the last eval.

Writes ``curves.png`` (lap ratio and off-course time against minutes, one line per seed) in the
bench folder and prints one JSON line last. Goals (issue 10, Maggiore, median of 3 seeds over
30 minutes): first clean lap <= 3 min, best <= 1.03x, consistency >= 0.8.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MARKS_MIN = (10.0, 20.0, 30.0)
GOALS = {"first_clean_lap_min": 3.0, "best_ratio": 1.03, "consistency": 0.8}


def ratio_at(evals: list[dict], reference_s: float, minute: float) -> float | None:
    """Best clean lap so far / reference, over the evals reported by ``minute``."""
    laps = [e["best_lap_s"] for e in evals if e["minutes"] <= minute + 1e-9 and _finite(e.get("best_lap_s"))]
    return round(min(laps) / reference_s, 4) if laps else None


def consistency(evals: list[dict], last: int = 5) -> float | None:
    tail = [e for e in evals if e.get("cars")][-last:]
    return round(statistics.fmean(e.get("clean_share", 0.0) for e in tail), 3) if tail else None


def updates_per_s(evals: list[dict]) -> float | None:
    if len(evals) < 2 or evals[-1]["minutes"] <= evals[0]["minutes"]:
        return None
    return round((evals[-1]["updates"] - evals[0]["updates"]) / (60.0 * (evals[-1]["minutes"] - evals[0]["minutes"])), 1)


def _finite(x) -> bool:
    return x is not None and x == x and x not in (float("inf"), float("-inf"))


def seed_figures(summary: dict) -> dict:
    evals, ref = summary["evals"], summary["reference_lap_s"]
    best = summary["best_lap_s"]
    return {
        "first_clean_lap_min": None if summary["first_clean_lap_min"] is None else round(summary["first_clean_lap_min"], 2),
        # a mark past the run's end has no figure (a 10-minute run says nothing about minute 30)
        **{f"ratio_at_{int(m)}": ratio_at(evals, ref, m) if summary["minutes"] >= m - 0.5 else None for m in MARKS_MIN},
        "best_ratio": round(best / ref, 4) if _finite(best) else None,
        "consistency": consistency(evals),
        "updates_per_s": updates_per_s(evals),
        "updates": summary["updates"],
        "minutes": round(summary["minutes"], 1),
        "evals": len(evals),
    }


def median(values: list) -> float | None:
    """The median with a missing figure counted as the worst (no clean lap is worse than any)."""
    if not values:
        return None
    keyed = sorted(values, key=lambda v: float("inf") if v is None else v)
    mid = len(keyed) // 2
    if len(keyed) % 2:
        return keyed[mid]
    a, b = keyed[mid - 1], keyed[mid]
    return None if a is None or b is None else (a + b) / 2


def plot(curves: dict[int, dict], reference_s: float, path: Path) -> None:
    from sophy.reports.training_plots import competence_curves

    runs = {}
    for seed, summary in curves.items():
        ev = summary["evals"]
        runs[f"seed {seed}"] = {
            "minutes": [e["minutes"] for e in ev],
            "ratio": [e["best_lap_s"] / reference_s if _finite(e.get("best_lap_s")) else float("nan") for e in ev],
            "off_course_s": [e.get("off_course_s", float("nan")) for e in ev],
        }
    competence_curves(runs, path, GOALS["best_ratio"])


def run_seed(track: str, minutes: float, seed: int, extra: list[str], folder: Path) -> dict:
    runs = folder / f"seed{seed}"
    runs.mkdir(parents=True)
    cmd = [sys.executable, "-m", "sophy.cli.main", "train", f"track={track}", "experiment=time_trial",
           f"trainer.max_minutes={minutes}", f"seed={seed}", *extra]
    proc = subprocess.run(cmd, cwd=ROOT, env={**os.environ, "SOPHY_RUNS_DIR": str(runs)}, capture_output=True, text=True)
    print(proc.stdout[-1200:], flush=True)
    if proc.returncode != 0:
        print(proc.stderr[-3000:], file=sys.stderr)
        raise SystemExit(proc.returncode)
    run_dir = next((runs / "train").iterdir())
    return json.loads((run_dir / "summary.json").read_text())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("minutes", nargs="?", type=float, default=30.0)
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--track", default="maggiore")
    args, extra = parser.parse_known_args()
    if args.seeds < 1 or args.minutes <= 0:
        parser.error("--seeds must be >= 1 and minutes > 0")
    folder = ROOT / "runs" / "bench" / f"competence-{args.track}-{time.strftime('%Y%m%d-%H%M%S')}"
    t0 = time.time()
    summaries = {seed: run_seed(args.track, args.minutes, seed, extra, folder) for seed in range(args.seeds)}
    per_seed = {seed: seed_figures(s) for seed, s in summaries.items()}
    keys = ("first_clean_lap_min", *(f"ratio_at_{int(m)}" for m in MARKS_MIN), "best_ratio", "consistency", "updates_per_s")
    med = {k: median([f[k] for f in per_seed.values()]) for k in keys}
    # consistency: higher is better, so its median counts a missing figure as 0
    med["consistency"] = median([f["consistency"] or 0.0 for f in per_seed.values()])
    reference_s = next(iter(summaries.values()))["reference_lap_s"]
    plot(summaries, reference_s, folder / "curves.png")
    for seed, f in per_seed.items():
        print(f"seed {seed}: " + ", ".join(f"{k} {v}" for k, v in f.items()))
    goal_met = (med["first_clean_lap_min"] is not None and med["first_clean_lap_min"] <= GOALS["first_clean_lap_min"]
                and med["best_ratio"] is not None and med["best_ratio"] <= GOALS["best_ratio"]
                and med["consistency"] is not None and med["consistency"] >= GOALS["consistency"])
    print(json.dumps({
        "bench": "time_to_competence", "track": args.track, "minutes": args.minutes, "seeds": args.seeds,
        "extra": extra, "reference_lap_s": reference_s, "wall_s": round(time.time() - t0),
        "median": med, "per_seed": per_seed, "goals": GOALS, "goal_met": bool(goal_met),
        "curves_png": str(folder / "curves.png"),
    }))


if __name__ == "__main__":
    main()
