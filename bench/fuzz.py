"""Simulator fuzz: 10^6 car-steps of random packs on every track with every car.

Usage: ``python bench/fuzz.py [--car-steps N] [--max-speed 100]``. Each (track, car) pair gets
an equal share of the car-steps, as packs of 20 cars in 4 worlds launched at up to
``--max-speed`` m/s (:func:`sophy.sim.fuzz.fuzz`). Reports NaN states, wall crossings,
energy-gaining contacts and over-speed car-steps per pair and in total; one JSON line last.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sophy.sim.car import car_names, get_car  # noqa: E402
from sophy.sim.fuzz import fuzz  # noqa: E402
from sophy.sim.track_io import get_track, track_names  # noqa: E402

BREACHES = ("nan", "wall_crossings", "energy_gaining_contacts", "over_speed")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--car-steps", type=int, default=10**6)
    p.add_argument("--max-speed", type=float, default=100.0)
    args = p.parse_args(argv)
    if args.car_steps < 1 or args.max_speed <= 0:
        print("error: --car-steps must be >= 1 and --max-speed > 0", file=sys.stderr)
        return 2
    combos = [(t, c) for t in track_names() for c in car_names()]
    t0 = time.perf_counter()
    per_pair, totals = {}, {k: 0 for k in (*BREACHES, "car_steps", "contact_steps")}
    for k, (t, c) in enumerate(combos):
        got = fuzz(get_track(t), get_car(c), -(-args.car_steps // len(combos)), seed=k, max_speed_mps=args.max_speed)
        per_pair[f"{t}/{c}"] = got
        for key in totals:
            totals[key] += got[key]
        print(f"{t}/{c}: {got}", flush=True)
    out = {"bench": "fuzz", **totals, "max_speed_mps": max(g["max_speed_mps"] for g in per_pair.values()),
           "wall_s": round(time.perf_counter() - t0, 1), "pairs": per_pair}
    print(json.dumps(out))
    return 0 if all(totals[k] == 0 for k in BREACHES) else 1


if __name__ == "__main__":
    sys.exit(main())
