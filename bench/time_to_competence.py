"""Time to competence: ``sophy train track=maggiore experiment=time_trial`` on the CPU defaults.

Usage: ``python bench/time_to_competence.py [minutes] [extra overrides...]`` (default 30 minutes).
Runs the real command in a fresh runs folder under ``runs/bench/``, then reads the run's summary:
minutes to the first clean lap, the best clean lap, and best lap / reference lap.
Goal (issue): a clean lap within 5 minutes and a ratio of at most 1.08 at 30 minutes.
Prints one JSON line last.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    minutes = float(sys.argv[1]) if len(sys.argv) > 1 else 30.0
    extra = sys.argv[2:]
    runs = ROOT / "runs" / "bench" / f"competence-{time.strftime('%Y%m%d-%H%M%S')}"
    runs.mkdir(parents=True)
    cmd = [sys.executable, "-m", "sophy.cli.main", "train", "track=maggiore", "experiment=time_trial",
           f"trainer.max_minutes={minutes}", *extra]
    t0 = time.time()
    proc = subprocess.run(cmd, cwd=ROOT, env={**os.environ, "SOPHY_RUNS_DIR": str(runs)}, capture_output=True, text=True)
    wall = time.time() - t0
    print(proc.stdout[-2000:])
    if proc.returncode != 0:
        print(proc.stderr[-3000:], file=sys.stderr)
        raise SystemExit(proc.returncode)
    run_dir = next((runs / "train").iterdir())
    summary = json.loads((run_dir / "summary.json").read_text())
    cfg = (run_dir / "config.yaml").read_text()
    n_step = next(int(line.split(":")[1]) for line in cfg.splitlines() if line.strip().startswith("n_step:"))
    best = summary["best_lap_s"]
    ratio = best / summary["reference_lap_s"] if best and best != float("inf") else None
    evals = [{"minutes": round(e["minutes"], 2), "best_lap_s": e.get("best_lap_s"), "laps": e.get("laps"),
              "off_course_s": round(e.get("off_course_s", 0.0), 2)} for e in summary["evals"]]
    print(json.dumps({
        "bench": "time_to_competence", "command": " ".join(cmd[3:]), "minutes": round(summary["minutes"], 1),
        "wall_s": round(wall), "n_step": n_step, "updates": summary["updates"], "car_steps": summary["car_steps"],
        "car_steps_per_update": round(summary["car_steps"] / max(summary["updates"], 1), 1),
        "first_clean_lap_min": summary["first_clean_lap_min"], "best_lap_s": best if ratio else None,
        "reference_lap_s": summary["reference_lap_s"], "best_lap_ratio": round(ratio, 4) if ratio else None,
        "goal_first_clean_lap_min": 5.0, "goal_ratio_30min": 1.08,
        "goal_met": bool(ratio and summary["first_clean_lap_min"] is not None and summary["first_clean_lap_min"] <= 5.0 and ratio <= 1.08),
        "evals": evals,
    }))


if __name__ == "__main__":
    main()
