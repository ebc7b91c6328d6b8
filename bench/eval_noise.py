"""Eval noise: the same checkpoint evaluated from several launch seeds, against its neighbours.

Usage: ``python bench/eval_noise.py CHECKPOINT [CHECKPOINT ...] [--seeds K] [--track NAME]``.

Each checkpoint drives the training runs' own eval task (a 1v0 world of 20 cars launched over
the lap at 70 % of the reference speed, exploit actions, one timed lap each) once per launch seed,
through the rollout worker. The spread of the clean-lap share across seeds of one checkpoint is
evaluation noise; the spread across checkpoints beyond it is learning instability. Prints one
JSON line last.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sophy.agent.config import QRSACConfig  # noqa: E402
from sophy.agent.qr_sac import load_checkpoint  # noqa: E402
from sophy.core.config import from_mapping  # noqa: E402
from sophy.env.config import EnvConfig  # noqa: E402
from sophy.env.features import FeatureConfig  # noqa: E402
from sophy.env.rewards import load_reward  # noqa: E402
from sophy.rollout.worker import RolloutWorker  # noqa: E402
from sophy.scenarios.spec import ScenarioMix  # noqa: E402
from sophy.scenarios.tasks import EVAL, Task  # noqa: E402
from sophy.sim.car import get_car  # noqa: E402
from sophy.sim.reference import reference_lap  # noqa: E402
from sophy.sim.track_io import get_track  # noqa: E402


def evaluate(path: str, track_name: str, seed: int) -> dict:
    state = load_checkpoint(path)
    feats = ((state.get("extra", {}).get("config") or {}).get("env") or {}).get("features")
    env = EnvConfig()
    env.features = from_mapping(FeatureConfig, feats, "features") if feats else FeatureConfig()
    track = get_track(track_name)
    car = get_car(track.default_car)
    mix = ScenarioMix.from_dict({"name": "tt", "scenarios": [{"name": "time_trial", "share": 1.0}]})
    worker = RolloutWorker(0, track, car, load_reward(track.default_reward), env, mix, None,
                           QRSACConfig.from_dict(state["config"]), n_worlds=1, n_cars=20, seed=seed)
    worker.set_weights(state["policy"], int(state["counters"]["updates"]))
    limit = 2 * reference_lap(track, car).standing_lap_time_s * 1.25 + 10.0
    reports = []
    while not reports:
        reports = worker.collect(100, lambda wid: Task(EVAL, "", seed, limit)).reports
    m = reports[0].metrics
    return {"seed": seed, "clean_share": m["clean_share"], "best_lap_s": m["best_lap_s"], "off_course_s": m["off_course_s"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--track", default="maggiore")
    args = parser.parse_args()
    rows = {}
    for path in args.checkpoints:
        runs = [evaluate(path, args.track, 1000 + k) for k in range(args.seeds)]
        shares = [r["clean_share"] for r in runs]
        rows[path] = {"clean_share": shares, "mean": round(statistics.fmean(shares), 3),
                      "std_over_seeds": round(statistics.pstdev(shares), 3),
                      "off_course_s": [round(r["off_course_s"], 2) for r in runs]}
        print(path, rows[path], flush=True)
    means = [r["mean"] for r in rows.values()]
    within = statistics.fmean(r["std_over_seeds"] for r in rows.values())
    print(json.dumps({"bench": "eval_noise", "track": args.track, "seeds": args.seeds, "checkpoints": rows,
                      "std_within_checkpoint": round(within, 3),
                      "std_between_checkpoints": round(statistics.pstdev(means), 3) if len(means) > 1 else None}))


if __name__ == "__main__":
    main()
