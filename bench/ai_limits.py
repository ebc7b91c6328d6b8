"""The built-in AI's learned limit per track: its speed factors, learned afresh on its own laps.

Usage: ``python bench/ai_limits.py [--tracks maggiore,seaside,...] [--write]``. Per track (its
default car): the sectors, the factors, the practice laps round by round, the learning's time,
and the teacher's clean lap (``check_ai_laps`` with skill noise, the fastest clean pace of
:data:`sophy.scenarios.teacher.PACES`) on the reference's profile and on the learned one, over the
reference lap. ``--write`` writes each limit to ``conf/ai_limit/``: the learned factors where the teacher laps
faster on them, else factors of 1 (the limits the
repository ships; :func:`sophy.sim.ai.limits.ai_limit`). Prints one JSON line last.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sophy.scenarios.ai_check import check_ai_laps  # noqa: E402
from sophy.sim.ai import limits  # noqa: E402
from sophy.sim.ai.limits import PACES  # noqa: E402
from sophy.sim.car import get_car  # noqa: E402
from sophy.sim.reference import reference_lap  # noqa: E402
from sophy.sim.track_io import get_track  # noqa: E402

SHIPPED = "maggiore,seaside,sarthe,oval,monza,suzuka,spa,silverstone"


def teacher_lap(track, car, limit) -> dict:
    """The fastest clean pace of PACES driving ``limit``'s profile, and its lap over the reference."""
    for pace in PACES:
        check = check_ai_laps(track, car, pace=pace, speed=limit.speed)
        if check.ok:
            return {"pace": pace, "ratio": round(check.pace_ratio, 4)}
    return {"pace": None, "ratio": None}


def bench_track(name: str, write: bool) -> dict:
    track = get_track(name)
    car = get_car(track.default_car)
    ref = reference_lap(track, car)
    t0 = time.perf_counter()
    learned = limits.learn_limit(track, car, ref)
    seconds = time.perf_counter() - t0
    n = int(learned.sector.max()) + 1
    plain = limits.AILimit(track.name, car.name, learned.sector, np.ones(n), ref.speed)
    out = {"track": name, "car": car.name, "sectors": n, "learn_s": round(seconds, 1),
           "factors": [round(float(f), 3) for f in learned.factors],
           "practice_laps": [round(h["lap_s"] / ref.lap_time_s, 4) for h in learned.history],
           "practice_faults": [h["faults"] for h in learned.history],
           "teacher_reference_profile": teacher_lap(track, car, plain),
           "teacher_learned": teacher_lap(track, car, learned)}
    better = (out["teacher_learned"]["ratio"] is not None and (out["teacher_reference_profile"]["ratio"] is None
              or out["teacher_learned"]["ratio"] < out["teacher_reference_profile"]["ratio"]))
    out["shipped"] = "learned" if better else "reference"
    if write:
        # The repository ships the learned factors only where the teacher laps faster on them.
        chosen = learned if better else plain
        path = limits.shipped_path(track, car)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(limits.to_entry(chosen, track, car), indent=1) + "\n")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tracks", default=SHIPPED)
    parser.add_argument("--write", action="store_true", help="write the learned limits to conf/ai_limit/")
    args = parser.parse_args()
    results = []
    for name in args.tracks.split(","):
        results.append(bench_track(name, args.write))
        print(json.dumps(results[-1]), flush=True)
    print(json.dumps({"bench": "ai_limits", "tracks": results}))


if __name__ == "__main__":
    main()
