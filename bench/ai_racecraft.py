"""The built-in AI as a racer: its teacher's lap, a faster AI through a slower field, a 20-car grid.

Usage: ``python bench/ai_racecraft.py [--tracks maggiore,seaside,sarthe] [--races 6] [--laps 2]
[--seed 0]``. Per track:

- **teacher**: the teacher's pace (:func:`sophy.scenarios.teacher.fastest_clean_pace`, the
  fastest pace at which four AI cars with skill noise lap cleanly) and its clean lap over the
  reference lap, found afresh (not from the disk cache);
- **from the back**: one AI at the teacher's pace starts last of 8 behind 7 AI at the track's
  ``ai_pace``, ``--laps`` laps from a standing grid, ``--races`` races (race k takes seed
  ``--seed + k``, and each race draws its own AI skill and launch from it). Per race the fast
  car's place after the stewards' penalties, its clean passes and penalties; over the field the
  at-fault collisions, penalties and retirements (DNF); where the fast car gained or lost places
  (race lap and section), and the share of its race it spent within 1 s behind a car slower
  than it drives alone over the same laps;
- **grid**: 20 AI cars at the track's pace from a standing grid, 1 lap: how many got away (more
  than 20 m) in the first 10 s, the slowest car's distance then, retirements and the field's
  at-fault collisions and penalties.

The statistics are :mod:`sophy.env.race_stats`'s and the stewards' (:mod:`sophy.race.stewards`).
Prints one JSON line last.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sophy.scenarios.teacher import fastest_clean_pace  # noqa: E402
from sophy.race import Entry, follow_share, grid_positions, run_race  # noqa: E402
from sophy.race import StewardsConfig  # noqa: E402
from sophy.sim.car import get_car  # noqa: E402
from sophy.sim.track_io import get_track  # noqa: E402
from sophy.sim.world import STEP_DT  # noqa: E402

FAST, FIELD = "fast_ai", "builtin_ai"
AWAY_M = 20.0  # a grid car that has driven this far in the first AWAY_S has got away
AWAY_S = 10.0


def from_the_back(track, car, pace: float, laps: int, seed: int, alone_mps: float) -> dict:
    entries = [Entry(FIELD, pace=track.ai_pace)] * 7 + [Entry(FAST, pace=pace)]
    res = run_race(track, car, entries, laps=laps, seed=seed)
    cars = res.cars
    fast = cars[cars["entry"] == FAST].iloc[0]
    changes = res.place_changes[res.place_changes["car"] == 7]
    return {"seed": seed, "place": int(fast["place"]), "road_place": int(fast["road_place"]),
            "follow_share": round(follow_share(res, 7, alone_mps), 3),
            "place_changes": [f"L{r.lap} {r.section} {r.from_place}>{r.to_place}" for r in changes.itertuples()],
            "clean_passes": int(fast["clean_passes"]), "fast_penalties": int(fast["penalties"]),
            "field_at_fault": int(cars["at_fault_collisions"].sum()), "field_penalties": int(cars["penalties"].sum()),
            "dnf": int((~cars["finished"]).sum())}


def grid_start(track, car, seed: int, cars: int = 20) -> dict:
    """20 cars, a standing grid, 1 lap: who got away and whether the field stayed whole."""
    s0, _ = grid_positions(track, cars, car_width_m=car.width_m)
    res = run_race(track, car, [Entry(FIELD, pace=track.ai_pace)] * cars, laps=1, seed=seed, record=True)
    at = min(int(AWAY_S / STEP_DT), len(res.trace["distance"]) - 1)
    driven = res.trace["distance"][at] - res.trace["distance"][0]
    table = res.cars
    return {"away_10s": int((driven > AWAY_M).sum()), "slowest_10s_m": round(float(driven.min()), 1),
            "grid_depth_m": round(float(np.ptp(s0)), 1), "dnf": int((~table["finished"]).sum()),
            "at_fault": int(table["at_fault_collisions"].sum()), "penalties": int(table["penalties"].sum())}


def bench_track(name: str, races: int, laps: int, seed: int) -> dict:
    track = get_track(name)
    car = get_car(track.default_car)
    t0 = time.perf_counter()
    teacher = fastest_clean_pace(track, car, use_disk=False)
    alone = run_race(track, car, [Entry(FAST, pace=teacher.pace)], laps=laps, seed=seed, stewards=StewardsConfig(enabled=False))
    alone_mps = float(alone.cars["mean_speed_mps"].iloc[0])
    back = [from_the_back(track, car, teacher.pace, laps, seed + k, alone_mps) for k in range(races)]
    places = [r["place"] for r in back]
    grid = grid_start(track, car, seed)
    out = {
        "teacher_pace": teacher.pace, "teacher_ratio": round(teacher.ratio, 4), "field_pace": track.ai_pace,
        "back_places": places, "back_median_place": statistics.median(places),
        "back_clean_passes": [r["clean_passes"] for r in back],
        "back_follow_share": [r["follow_share"] for r in back],
        "back_place_changes": [r["place_changes"] for r in back],
        "field_at_fault_per_race": round(sum(r["field_at_fault"] for r in back) / races, 2),
        "field_penalties_per_race": round(sum(r["field_penalties"] for r in back) / races, 2),
        "dnf": sum(r["dnf"] for r in back), "grid_20": grid, "seconds": round(time.perf_counter() - t0, 1),
    }
    print(f"{name}: teacher pace {teacher.pace:.2f} ({teacher.ratio:.4f}x); from the back of 7 at {track.ai_pace:.2f}: "
          f"places {places} (median {out['back_median_place']}), clean passes {out['back_clean_passes']}, "
          f"behind a slower car {out['back_follow_share']}, "
          f"field at fault {out['field_at_fault_per_race']}/race, DNF {out['dnf']}; 20-car grid: {grid}", flush=True)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tracks", default="maggiore,seaside,sarthe")
    parser.add_argument("--races", type=int, default=6)
    parser.add_argument("--laps", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.races < 1 or args.laps < 1:
        print("error: --races and --laps must be at least 1", file=sys.stderr)
        return 2
    results = {name: bench_track(name, args.races, args.laps, args.seed) for name in args.tracks.split(",")}
    print(json.dumps({"bench": "ai_racecraft", "races": args.races, "laps": args.laps, "tracks": results}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
