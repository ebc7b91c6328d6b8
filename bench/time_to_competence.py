"""Time to competence: ``sophy train experiment=time_trial`` on the CPU defaults, over seeds.

Usage::

    python bench/time_to_competence.py --updates 40000 [--seeds K] [--track NAME] [overrides...]
    python bench/time_to_competence.py [minutes] [--seeds K] [--track NAME] [overrides...]
    python bench/time_to_competence.py --read FOLDER [FOLDER ...]   # figures of finished runs

Runs the real command once per seed (``seed=0..K-1``), one after another, each in a fresh runs
folder under ``runs/bench/``, to a number of learner updates (``--updates``: the host's speed
varies 2-3x from hour to hour, learning per update much less) or of minutes, and reads each
run's ``summary.json``. Per seed and as the median:

- ``first_clean_lap_updates`` and ``first_clean_lap_min``: the first eval holding a clean lap;
- ``ratio_at_10k`` / ``ratio_at_20k`` / ``ratio_at_40k``: the best clean lap so far / the
  reference lap at that update count (``ratio_at_10/20/30``: at those minutes);
- ``consistency``: the mean share of eval cars with a clean lap over the last 5 evals, and
  ``consistency_cars``, how many eval cars that mean pools (an eval's share alone, 20 cars,
  has a standard error of about 0.11; five of them about 0.05);
- ``updates_per_s``: learner updates per second between the first and the last eval;
- ``held``: the mean clean share of *every* eval from 1,000 updates on (how the run holds, not
  only its end), and ``worst_after_1k``, the least clean share of those evals;
- ``margin_at_10k`` ... ``margin_at_60k``: the best clean lap by that update mark over the
  teacher's (below 1.0 is past the teacher); ``best_policy_ratio``: the lap of the best clean
  policy the run kept (``checkpoints/best/``, from an eval with every car clean);
  ``handover_at``: the update at which the hand-over from the teacher began, if it did;
- ``teacher_ratio`` (once, not per seed): the teacher's clean lap over the reference lap on that
  track and car, the built-in AI at its fastest clean pace (``sophy/scenarios/teacher.py``): the
  bar a learned driver must beat.

- a proposal run's ``rl_share_*`` (the actor's share of the hybrid's choices in evals),
  ``acting_rl_share_*`` and ``target_rl_share_*`` (in training and in the critics' target),
  each the mean from 1,000 updates on and the last, and the actor alone's ``actor_best_ratio``,
  ``actor_margin`` and ``actor_held``; ``worst_after_first_clean``, the least clean share of the
  evals from the first fully clean one on;
- ``laps``: the run's deployed driver on one flying lap beside the teacher's (``sophy laps``):
  the lap times and the sections where it gains (``gains``) and loses (``losses``) most on the
  teacher.

``--read`` takes run folders (``runs/.../train/<stamp>``) or folders holding them (a bench
folder, a multirun) and reports the same figures, one seed per run found.

Writes ``curves.png`` (lap ratio and off-course time against minutes, one line per seed) in the
bench folder and prints one JSON line last. Goals (issue 24, Maggiore, median of 3 seeds to
40,000 updates): first clean lap <= 3,000 updates, <= 1.08x by 10,000 and <= 1.03x by 40,000,
consistency >= 0.9.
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
MARKS_UPDATES = (1_000, 10_000, 20_000, 40_000, 60_000)
GOALS = {"first_clean_lap_updates": 3000, "ratio_at_10k": 1.08, "ratio_at_40k": 1.03, "consistency": 0.9}


def ratio_at(evals: list[dict], reference_s: float, mark: float, key: str = "minutes") -> float | None:
    """Best clean lap so far / reference, over the evals reported by ``mark`` (of ``key``)."""
    laps = [e["best_lap_s"] for e in evals if e[key] <= mark + 1e-9 and _finite(e.get("best_lap_s"))]
    return round(min(laps) / reference_s, 4) if laps else None


def consistency(evals: list[dict], last: int = 5) -> tuple[float | None, int]:
    """The mean clean share of the last ``last`` evals, and the eval cars it pools."""
    tail = [e for e in evals if e.get("cars")][-last:]
    if not tail:
        return None, 0
    return round(statistics.fmean(e.get("clean_share", 0.0) for e in tail), 3), int(sum(e["cars"] for e in tail))


def held(evals: list[dict], from_updates: int = 1000) -> tuple[float | None, float | None]:
    """The mean and the least clean share of every eval from ``from_updates`` updates on."""
    shares = [e.get("clean_share", 0.0) for e in evals
              if e.get("cars") and e.get("policy_updates", e["updates"]) >= from_updates]
    if not shares:
        return None, None
    return round(statistics.fmean(shares), 3), round(min(shares), 3)


def teacher_ratio(track: str, extra: list[str]) -> float | None:
    """The teacher's clean lap / the reference lap on ``track`` (with the ``car=`` of the
    overrides, else the track's default car)."""
    sys.path.insert(0, str(ROOT))
    from sophy.scenarios.teacher import fastest_clean_pace
    from sophy.sim.car import get_car
    from sophy.sim.track_io import get_track

    t = get_track(track)
    car = next((e.split("=", 1)[1] for e in extra if e.startswith("car=")), t.default_car)
    found = fastest_clean_pace(t, get_car(car))
    return round(found.ratio, 4) if _finite(found.ratio) else None


def first_clean(evals: list[dict]) -> dict | None:
    return next((e for e in evals if _finite(e.get("best_lap_s"))), None)


def updates_per_s(evals: list[dict]) -> float | None:
    if len(evals) < 2 or evals[-1]["minutes"] <= evals[0]["minutes"]:
        return None
    return round((evals[-1]["updates"] - evals[0]["updates"]) / (60.0 * (evals[-1]["minutes"] - evals[0]["minutes"])), 1)


def _finite(x) -> bool:
    return x is not None and x == x and x not in (float("inf"), float("-inf"))


def seed_figures(summary: dict, teacher: float | None = None) -> dict:
    """One seed's figures; with ``teacher`` (the teacher's lap / the reference) also the margin
    over the teacher at each update mark: the best clean lap so far / the teacher's lap (below 1
    is faster than the teacher)."""
    evals, ref = summary["evals"], summary["reference_lap_s"]
    best = summary["best_lap_s"]
    policy_lap = summary.get("best_policy_lap_s")
    first = first_clean(evals)
    share, cars = consistency(evals)
    kept, worst = held(evals)
    figures = {
        # the updates of the weights that drove it (the eval reports once its lap is done), and
        # the updates when the report came in
        "first_clean_lap_updates": None if first is None else int(first.get("policy_updates", first["updates"])),
        "first_clean_lap_reported_updates": None if first is None else int(first["updates"]),
        "first_clean_lap_min": None if summary["first_clean_lap_min"] is None else round(summary["first_clean_lap_min"], 2),
        # a mark past the run's end has no figure (a 10k-update run says nothing about 40k)
        **{f"ratio_at_{m // 1000}k": ratio_at(evals, ref, m, "updates") if summary["updates"] >= m * 0.99 else None
           for m in MARKS_UPDATES},
        **{f"ratio_at_{int(m)}": ratio_at(evals, ref, m) if summary["minutes"] >= m - 0.5 else None for m in MARKS_MIN},
        "best_ratio": round(best / ref, 4) if _finite(best) else None,
        # the best clean policy the run kept (checkpoints/best/: an eval with every car clean)
        "best_policy_ratio": round(policy_lap / ref, 4) if _finite(policy_lap) else None,
        "consistency": share,
        "consistency_cars": cars,
        "held": kept,
        "worst_after_1k": worst,
        "updates_per_s": updates_per_s(evals),
        "updates": summary["updates"],
        "minutes": round(summary["minutes"], 1),
        "evals": len(evals),
        "handover_at": next((e.get("handover_at") for e in evals if e.get("handover_at") is not None), None),
        **proposal_figures(evals, ref, teacher),
    }
    # the margin over the teacher at each update mark, from the best clean lap by then
    for m in MARKS_UPDATES[1:]:
        r = figures[f"ratio_at_{m // 1000}k"]
        figures[f"margin_at_{m // 1000}k"] = round(r / teacher, 4) if r is not None and teacher else None
    return figures


def proposal_figures(evals: list[dict], reference_s: float, teacher: float | None) -> dict:
    """A proposal run's figures (``algo.teacher_role=proposal``; {} for another run): the share
    of the policy's actions among the hybrid's choices in evals, when acting in training and in
    the critics' target (the mean over the evals from 1,000 updates on, and the last), and the
    actor alone's best clean lap (over the reference and over the teacher's lap) and held."""
    if not any("rl_share" in e for e in evals):
        return {}
    late = [e for e in evals if e.get("policy_updates", e["updates"]) >= 1000]

    def mean_last(key: str) -> tuple[float | None, float | None]:
        values = [e[key] for e in late if _finite(e.get(key))]
        return (round(statistics.fmean(values), 3), round(values[-1], 3)) if values else (None, None)

    out = {}
    for key in ("rl_share", "acting_rl_share", "target_rl_share"):
        out[f"{key}_mean"], out[f"{key}_last"] = mean_last(key)
    laps = [e["actor_best_lap_s"] for e in evals if _finite(e.get("actor_best_lap_s"))]
    actor = round(min(laps) / reference_s, 4) if laps else None
    shares = [e.get("actor_clean_share", 0.0) for e in late if e.get("actor_cars")]
    out.update({
        "actor_best_ratio": actor,
        "actor_margin": round(actor / teacher, 4) if actor is not None and teacher else None,
        "actor_held": round(statistics.fmean(shares), 3) if shares else None,
        # every eval after the first fully clean one (the acceptance's "none below 0.8")
        "worst_after_first_clean": _worst_after_first_clean(evals),
    })
    return out


def _worst_after_first_clean(evals: list[dict]) -> float | None:
    first = next((i for i, e in enumerate(evals) if e.get("cars") and e.get("clean_share", 0.0) >= 1.0), None)
    if first is None:
        return None
    return round(min(e.get("clean_share", 0.0) for e in evals[first:] if e.get("cars")), 3)


def lap_figures(run_dir: str | None) -> dict | None:
    """The run's deployed driver (its best clean policy, else its latest checkpoint) on one flying
    lap beside the teacher's (``sophy laps``): the lap times and the three sections where it gains
    and loses most on the teacher. None without a checkpoint."""
    if run_dir is None:
        return None
    sys.path.insert(0, str(ROOT))
    from sophy.core.errors import CheckpointError
    from sophy.selection.laps import checkpoint_laps, checkpoint_of, gains_and_losses, section_table

    try:
        path = checkpoint_of(run_dir)
        found = checkpoint_laps(str(path))
    except CheckpointError:
        return None
    track, laps = found.track, found.laps
    lap = lambda name: round(laps[name].lap_s, 3) if _finite(laps[name].lap_s) else None  # noqa: E731
    clean = laps["driver"].clean  # the sections of a lap that left the track say nothing of pace
    return {"checkpoint": str(path), "driver_lap_s": lap("driver"), "driver_clean": clean,
            "teacher_lap_s": lap("teacher"), "reference_lap_s": lap("reference"),
            **(gains_and_losses(section_table(track, laps)) if clean else {"gains": None, "losses": None})}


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


def plot(curves: dict[str, dict], reference_s: float, path: Path) -> None:
    from sophy.reports.training_plots import competence_curves

    runs = {}
    for name, summary in curves.items():
        ev = summary["evals"]
        runs[name] = {
            "minutes": [e["minutes"] for e in ev],
            "ratio": [e["best_lap_s"] / reference_s if _finite(e.get("best_lap_s")) else float("nan") for e in ev],
            "off_course_s": [e.get("off_course_s", float("nan")) for e in ev],
        }
    competence_curves(runs, path, GOALS["ratio_at_40k"])


def run_seed(track: str, limit: list[str], seed: int, extra: list[str], folder: Path) -> dict:
    runs = folder / f"seed{seed}"
    runs.mkdir(parents=True)
    cmd = [sys.executable, "-m", "sophy.cli.main", "train", f"track={track}", "experiment=time_trial",
           *limit, f"seed={seed}", *extra]
    proc = subprocess.run(cmd, cwd=ROOT, env={**os.environ, "SOPHY_RUNS_DIR": str(runs)}, capture_output=True, text=True)
    print(proc.stdout[-1200:], flush=True)
    if proc.returncode != 0:
        print(proc.stderr[-3000:], file=sys.stderr)
        raise SystemExit(proc.returncode)
    run_dir = next((runs / "train").iterdir())
    return {**json.loads((run_dir / "summary.json").read_text()), "run_dir": str(run_dir)}


def find_summaries(folders: list[str]) -> dict[str, dict]:
    """Every ``summary.json`` under the given folders (a run folder, or any folder above runs)."""
    found = {}
    for folder in folders:
        path = Path(folder)
        listed = [path / "summary.json"] if (path / "summary.json").is_file() else path.rglob("summary.json")
        for summary in sorted(x for x in listed if "mlartifacts" not in x.parts):  # not MLflow's copies
            found[str(summary.parent.relative_to(path) if summary.parent != path else path.name)] = {
                **json.loads(summary.read_text()), "run_dir": str(summary.parent)}
    return found


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def goal_met(med: dict) -> bool:
    def at_most(key):
        return med[key] is not None and med[key] <= GOALS[key]
    return bool(at_most("first_clean_lap_updates") and at_most("ratio_at_10k") and at_most("ratio_at_40k")
                and med["consistency"] is not None and med["consistency"] >= GOALS["consistency"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.usage = "%(prog)s [minutes] [--updates N] [--seeds K] [--track T] [--read FOLDER ...] [overrides ...]"
    parser.add_argument("--updates", type=int, default=None, help="run each seed to this many learner updates")
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--track", default="maggiore")
    parser.add_argument("--read", nargs="+", metavar="FOLDER", help="report finished runs instead of training")
    argv = sys.argv[1:]
    minutes = float(argv.pop(0)) if argv and _is_number(argv[0]) else None  # optional, first
    args, extra = parser.parse_known_args(argv)
    args.minutes = minutes
    t0 = time.time()
    if args.read:
        summaries = find_summaries(args.read)
        if not summaries:
            parser.error(f"no summary.json under {' '.join(args.read)}")
        folder = Path(args.read[0])
    else:
        if args.seeds < 1 or (args.minutes is not None and args.minutes <= 0) or (args.updates is not None and args.updates < 1):
            parser.error("--seeds and --updates must be >= 1 and minutes > 0")
        if args.minutes is not None and args.updates is not None:
            parser.error("give minutes or --updates, not both")
        if args.updates is not None:  # epochs of trainer.epoch_updates (500 unless overridden)
            epoch = next((int(e.split("=", 1)[1]) for e in extra if e.startswith("trainer.epoch_updates=")), 500)
            limit = [f"trainer.max_epochs={-(-args.updates // epoch)}", "trainer.max_minutes=0"]
        else:
            limit = [f"trainer.max_minutes={args.minutes if args.minutes is not None else 30.0}"]
        folder = ROOT / "runs" / "bench" / f"competence-{args.track}-{time.strftime('%Y%m%d-%H%M%S')}"
        summaries = {f"seed {seed}": run_seed(args.track, limit, seed, extra, folder) for seed in range(args.seeds)}
    teacher = teacher_ratio(args.track, extra)
    per_seed = {name: {**seed_figures(s, teacher), "laps": lap_figures(s.get("run_dir"))} for name, s in summaries.items()}
    keys = ("first_clean_lap_updates", "first_clean_lap_min", *(f"ratio_at_{m // 1000}k" for m in MARKS_UPDATES),
            *(f"ratio_at_{int(m)}" for m in MARKS_MIN), "best_ratio", "consistency", "held", "worst_after_1k",
            "updates_per_s", "best_policy_ratio", *(f"margin_at_{m // 1000}k" for m in MARKS_UPDATES[1:]))
    med = {k: median([f[k] for f in per_seed.values()]) for k in keys}
    # the clean shares: higher is better, so their medians count a missing figure as 0
    for key in ("consistency", "held", "worst_after_1k"):
        med[key] = median([f[key] or 0.0 for f in per_seed.values()])
    reference_s = next(iter(summaries.values()))["reference_lap_s"]
    plot(summaries, reference_s, folder / "curves.png")
    for name, f in per_seed.items():
        print(f"{name}: " + ", ".join(f"{k} {v}" for k, v in f.items()))
    print(json.dumps({
        "bench": "time_to_competence", "track": args.track, "minutes": args.minutes, "updates": args.updates,
        "seeds": len(summaries), "extra": extra, "reference_lap_s": reference_s,
        "teacher_ratio": teacher, "wall_s": round(time.time() - t0),
        "median": med, "per_seed": per_seed, "goals": GOALS, "goal_met": goal_met(med),
        "curves_png": str(folder / "curves.png"),
    }))


if __name__ == "__main__":
    main()
