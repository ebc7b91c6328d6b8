"""Racecraft: a checkpoint's team of 4 against 4 built-in AI cars, and 1 v 7 from the back.

Usage: ``python bench/race_vs_ai.py CKPT [--track maggiore|seaside|sarthe] [--races 6]
[--laps 2] [--back-races 3] [--pace P]``. ``CKPT`` is a checkpoint file or folder, an MLflow
model URI, or ``champion`` (the track's ``models:/sophy-<track>@champion``).

The 4 v 4 races alternate the grid: in even races the agents take the odd slots (1, 3, 5, 7),
in odd races the even ones. The AI drives at the track's pace unless ``--pace`` says otherwise.
Team points are 10-8-6-5-4-3-2-1 (double at Sarthe), by the places after the stewards'
penalties (:mod:`sophy.race.stewards`, the defaults of ``conf/select.yaml``; ``--no-stewards``
races without). Per race it reports the places, collisions and at-fault collisions of the agent
team, its penalties and warnings, how many of its at-fault collisions were on team-mates (from
the stewards' log), clean passes, off-course seconds and unfinished cars, where each agent car
gained or lost a place on the road (race lap and section), and the share of its race it spent
within 1 s behind a slower car (a car whose mean speed over the race was under the policy's own
over the same laps alone from the grid); then the totals, with the places gained and lost per
section. The 1 v 7 races start the agent last on the grid and report the same for it. Statistics are
:mod:`sophy.env.race_stats`'s. Race k takes seed ``--seed + k`` (the 1 v 7 races ``--seed + 100 + k``),
and every race draws its own AI skill and launch from it (:mod:`sophy.race.run`), so no two
races repeat; ``spread`` gives each headline figure's mean, sd, least and most over the races.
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

from sophy.core.errors import SophyInputError  # noqa: E402
from sophy.env.rewards import load_reward  # noqa: E402
from sophy.reports.run_store import local_path  # noqa: E402
from sophy.race import Entry, follow_share, load_racer, run_race  # noqa: E402
from sophy.selection.scoring import place_points  # noqa: E402
from sophy.race.stewards import COLLISION, HEAVY_COLLISION, LIGHT_CONTACT, StewardsConfig  # noqa: E402
from sophy.sim.car import get_car  # noqa: E402
from sophy.sim.track_io import get_track, load_track_spec, track_names  # noqa: E402

AGENT, AI = "agent", "builtin_ai"
CONTACTS = (COLLISION, HEAVY_COLLISION, LIGHT_CONTACT)  # the stewards' verdicts on at-fault collisions


def place_changes(res, cars) -> list[dict]:
    """Where the cars ``cars`` (grid indices) gained or lost a place on the road: race lap,
    section, the place before and after, in race order."""
    df = res.place_changes
    df = df[df["car"].isin(list(cars))]
    return [{"car": int(r.car) + 1, "lap": int(r.lap), "section": r.section, "from": int(r.from_place), "to": int(r.to_place)}
            for r in df.itertuples()]


def by_section(changes: list[dict]) -> dict:
    """Places gained and lost per section over a list of :func:`place_changes`."""
    out: dict[str, dict[str, int]] = {}
    for c in changes:
        row = out.setdefault(c["section"], {"gained": 0, "lost": 0})
        row["gained" if c["to"] < c["from"] else "lost"] += abs(c["from"] - c["to"])
    return dict(sorted(out.items(), key=lambda kv: -(kv[1]["gained"] + kv[1]["lost"])))


def solo_speed(track, car, policy, features, laps: int, seed: int) -> float:
    """The policy's mean speed over a race of ``laps`` laps alone from the grid: its pace with
    nobody in the way, against which a car ahead of it counts as slower."""
    res = run_race(track, car, [Entry(AGENT, policy)], laps=laps, features=features, seed=seed,
                   stewards=StewardsConfig(enabled=False))
    return float(res.cars["mean_speed_mps"].iloc[0])


def team_race(track, car, policy, features, laps: int, seed: int, pace: float | None, swap: bool, double: bool,
              stewards: StewardsConfig, alone_mps: float) -> dict:
    entries = []
    for slot in range(8):
        agent_slot = (slot % 2 == 1) if swap else (slot % 2 == 0)
        entries.append(Entry(AGENT, policy) if agent_slot else Entry(AI, pace=pace))
    res = run_race(track, car, entries, laps=laps, reward=load_reward(track.default_reward), features=features, seed=seed,
                   stewards=stewards)
    cars = res.cars
    points, road = {AGENT: 0, AI: 0}, {AGENT: 0, AI: 0}
    for row in cars.itertuples():
        points[row.entry] += place_points(int(row.place), double)
        road[row.entry] += place_points(int(row.road_place), double)
    agents = cars[cars["entry"] == AGENT]
    log = res.incidents
    fouls = log[log["car"].str.startswith(f"{AGENT}@") & log["incident"].isin(CONTACTS)] if stewards.enabled else log
    return {
        "grid": "even" if swap else "odd",
        "points": points,
        "road_points": road,  # by the order on the road, before penalties
        "agent_places": sorted(int(p) for p in agents["place"]),
        "collisions": int(agents["collisions"].sum()),
        "at_fault_collisions": int(agents["at_fault_collisions"].sum()),
        "penalties": int(agents["penalties"].sum()),
        "penalty_s": round(float(agents["penalty_s"].sum()), 1),
        "warnings": int(agents["warnings"].sum()),
        "at_fault_on_team_mates": int(fouls["other"].astype(str).str.startswith(f"{AGENT}@").sum()) if len(fouls) else 0,
        "ai_penalties": int(cars[cars["entry"] == AI]["penalties"].sum()),
        "clean_passes": int(agents["clean_passes"].sum()),
        "passes": int(agents["passes"].sum()),
        "off_course_s": round(float(agents["off_course_s"].sum()), 2),
        "unfinished": int((~agents["finished"]).sum()),
        "ai_unfinished": int((~cars[cars["entry"] == AI]["finished"]).sum()),
        "distance_driven_m": round(float(agents["distance_driven_m"].mean()), 1),  # per agent car
        "gap_to_leader_m": round(float(agents["gap_to_leader_m"].mean()), 1),
        "place_changes": place_changes(res, agents.index),
        # each agent car's share of its race within 1 s behind a car slower than it drives alone
        "follow_share": [round(follow_share(res, int(k), alone_mps), 3) for k in agents.index],
        # each car's total time after penalties (finishers; null otherwise), in grid order
        "total_time_s": [round(float(t), 2) if np.isfinite(t) else None for t in cars["total_time_s"]],
    }


def from_the_back(track, car, policy, features, laps: int, seed: int, pace: float | None, stewards: StewardsConfig,
                  alone_mps: float) -> dict:
    entries = [Entry(AI, pace=pace) for _ in range(7)] + [Entry(AGENT, policy)]
    res = run_race(track, car, entries, laps=laps, reward=load_reward(track.default_reward), features=features, seed=seed,
                   stewards=stewards)
    me = res.cars.iloc[7]
    return {"place": int(me["place"]), "road_place": int(me["road_place"]), "passes": int(me["passes"]),
            "clean_passes": int(me["clean_passes"]), "at_fault_collisions": int(me["at_fault_collisions"]),
            "distance_driven_m": round(float(me["distance_driven_m"]), 1), "gap_to_leader_m": round(float(me["gap_to_leader_m"]), 1),
            "penalties": int(me["penalties"]), "warnings": int(me["warnings"]), "finished": bool(me["finished"]),
            "place_changes": place_changes(res, [7]), "follow_share": round(follow_share(res, 7, alone_mps), 3)}


def spread(values: list[float]) -> dict:
    """A figure over the races: mean, standard deviation, least and most."""
    v = np.asarray(values, float)
    return {"mean": round(float(v.mean()), 3), "sd": round(float(v.std(ddof=1)) if v.size > 1 else 0.0, 3),
            "min": round(float(v.min()), 3), "max": round(float(v.max()), 3)}


def per_race_spread(races: list[dict], back: list[dict]) -> dict:
    """Each headline figure's spread over the races (every race draws its own randomness)."""
    out = {
        "points_ratio": spread([r["points"][AGENT] / max(r["points"][AI], 1) for r in races]),
        "at_fault": spread([r["at_fault_collisions"] for r in races]),
        "penalties": spread([r["penalties"] for r in races]),
        "unfinished": spread([r["unfinished"] for r in races]),
    }
    out["follow_share"] = spread([s for r in races for s in r["follow_share"]])
    if back:
        out["from_the_back_place"] = spread([b["place"] for b in back])
        out["from_the_back_follow_share"] = spread([b["follow_share"] for b in back])
    return out


def changes_line(changes: list[dict]) -> str:
    return ", ".join(f"L{c['lap']} {c['section']} {c['from']}>{c['to']}" for c in changes) or "none"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoint")
    p.add_argument("--track", default="maggiore")
    p.add_argument("--races", type=int, default=6)
    p.add_argument("--laps", type=int, default=2)
    p.add_argument("--back-races", type=int, default=3)
    p.add_argument("--pace", type=float, default=None, help="AI pace (fraction of the reference speed); default: the track's")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--tracking-uri", default=None)
    p.add_argument("--no-stewards", action="store_true", help="race without penalties or warnings")
    args = p.parse_args(argv)
    try:
        if args.races < 1 or args.laps < 1 or args.back_races < 0:
            raise SophyInputError("--races and --laps must be >= 1, --back-races >= 0")
        if args.pace is not None and not 0.1 <= args.pace <= 1.05:
            raise SophyInputError("--pace must be in [0.1, 1.05]")
        track = get_track(args.track)
        car = get_car(track.default_car)
        uri = f"models:/sophy-{track.name}@champion" if args.checkpoint == "champion" else args.checkpoint
        policy, features = load_racer(local_path(uri, args.tracking_uri))
        double = bool(load_track_spec(track.name).get("double_points", False)) if track.name in track_names() else False
    except SophyInputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    stewards = StewardsConfig(enabled=not args.no_stewards)
    t0 = time.perf_counter()
    alone_mps = solo_speed(track, car, policy, features, args.laps, args.seed)
    print(f"alone: {alone_mps:.2f} m/s over {args.laps} laps from the grid", flush=True)
    races = []
    for k in range(args.races):
        r = team_race(track, car, policy, features, args.laps, args.seed + k, args.pace, swap=k % 2 == 1, double=double,
                      stewards=stewards, alone_mps=alone_mps)
        races.append(r)
        print(f"race {k + 1} ({r['grid']} grid): agents {r['agent_places']}, points {r['points'][AGENT]}-{r['points'][AI]}, "
              f"collisions {r['collisions']} (at fault {r['at_fault_collisions']}), penalties {r['penalties']} "
              f"(+{r['penalty_s']} s), warnings {r['warnings']}, clean passes {r['clean_passes']}, "
              f"off course {r['off_course_s']} s, unfinished {r['unfinished']}, behind a slower car {r['follow_share']}",
              flush=True)
        print(f"  places (agent car on the grid: lap section from>to): "
              + "; ".join(f"{g}: {changes_line([c for c in r['place_changes'] if c['car'] == g])}"
                          for g in sorted({c['car'] for c in r['place_changes']})), flush=True)
    back = [from_the_back(track, car, policy, features, args.laps, args.seed + 100 + k, args.pace, stewards, alone_mps)
            for k in range(args.back_races)]
    for k, b in enumerate(back):
        print(f"1 v 7 from the back, race {k + 1}: place {b['place']}, passes {b['passes']} (clean {b['clean_passes']}), "
              f"at fault {b['at_fault_collisions']}, penalties {b['penalties']}, warnings {b['warnings']}, "
              f"behind a slower car {b['follow_share']:.0%}; places {changes_line(b['place_changes'])}", flush=True)
    agent_pts = sum(r["points"][AGENT] for r in races)
    ai_pts = sum(r["points"][AI] for r in races)
    out = {
        "bench": "race_vs_ai", "checkpoint": args.checkpoint, "track": track.name, "car": car.name,
        "double_points": double, "ai_pace": args.pace if args.pace is not None else track.ai_pace, "races": args.races, "laps": args.laps,
        "team_points": {AGENT: agent_pts, AI: ai_pts},
        "points_ratio": round(agent_pts / ai_pts, 3) if ai_pts else None,
        "team_points_on_road": {k: sum(r["road_points"][k] for r in races) for k in (AGENT, AI)},
        "at_fault_per_race": round(sum(r["at_fault_collisions"] for r in races) / args.races, 2),
        "collisions_per_race": round(sum(r["collisions"] for r in races) / args.races, 2),
        "at_fault_on_team_mates_per_race": round(sum(r["at_fault_on_team_mates"] for r in races) / args.races, 2),
        "stewards": not args.no_stewards,
        "penalties_per_race": round(sum(r["penalties"] for r in races) / args.races, 2),
        "warnings_per_race": round(sum(r["warnings"] for r in races) / args.races, 2),
        "clean_passes": sum(r["clean_passes"] for r in races),
        "off_course_s": round(sum(r["off_course_s"] for r in races), 2),
        "agent_unfinished": sum(r["unfinished"] for r in races),
        "alone_speed_mps": round(alone_mps, 2),
        "places_by_section": by_section([c for r in races for c in r["place_changes"]]),
        "spread": per_race_spread(races, back),
        "per_race": races,
        "from_the_back": {"median_place": statistics.median(b["place"] for b in back) if back else None,
                          "follow_share": round(statistics.mean(b["follow_share"] for b in back), 3) if back else None,
                          "places_by_section": by_section([c for b in back for c in b["place_changes"]]), "races": back},
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
