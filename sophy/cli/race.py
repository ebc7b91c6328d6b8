"""``sophy race``: race any mix of checkpoints and the built-in AI on a track.

    sophy race --track oval ai ai runs/train/<stamp>/checkpoints/latest --laps 2
    sophy race --track maggiore champion ai ai ai

Entries take the grid in the order given (``ai`` is the built-in AI; ``champion`` is the
track's MLflow champion, ``models:/sophy-<track>@champion``; any other entry is a checkpoint
file or folder, or an MLflow model URI). Writes the results table, the replay trace (npz), a top-down GIF and a gap-to-leader
plot under ``runs/race/<stamp>/``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from sophy.cli.args import Parser
from sophy.core.errors import SophyInputError
from sophy.core.paths import runs_dir


def run(argv: list[str]) -> int:
    from sophy.env.rewards import load_reward
    from sophy.reports.race_render import FORMATS, parse_follow
    from sophy.reports.race_video import save_replay
    from sophy.reports.selection_report import gap_to_leader
    from sophy.race import run_race
    from sophy.race import StewardsConfig
    from sophy.sim.reference import reference_lap
    from sophy.sim.car import get_car
    from sophy.sim.track_io import get_track

    p = Parser(prog="sophy race")
    p.add_argument("entries", nargs="+", help="'ai' or a checkpoint path, one per car, pole first")
    p.add_argument("--track", default="maggiore")
    p.add_argument("--car", default=None)
    p.add_argument("--laps", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rolling-start", type=float, default=0.0, metavar="FRACTION",
                   help="0: a standing start; else the grid rolls off at this share of the reference speed")
    p.add_argument("--video", choices=FORMATS, default="gif",
                   help="the race video: mp4 (imageio-ffmpeg's ffmpeg), gif, or none (default gif)")
    p.add_argument("--follow", default="leader", metavar="leader|all|N",
                   help="the video's camera: the leader, the whole track, or car N (its grid slot)")
    p.add_argument("--no-video", action="store_true", help="the same as --video none")
    p.add_argument("--still", type=float, action="append", default=[], metavar="SECONDS",
                   help="also save the frame this far into the race as a PNG (repeatable)")
    p.add_argument("--no-stewards", action="store_true", help="race without penalties or warnings")
    p.add_argument("--actor-only", action="store_true",
                   help="a proposal run's checkpoints race as their actor alone, not the hybrid with the teacher")
    args = p.parse_args(argv)
    if not 1 <= len(args.entries) <= 20:
        raise SophyInputError("a race takes 1 to 20 entries")
    if not 0.0 <= args.rolling_start <= 1.0:
        raise SophyInputError("--rolling-start must be in [0, 1]")
    if any(not t > 0 for t in args.still):
        raise SophyInputError("--still must be a time into the race (s), > 0")
    try:
        follow = parse_follow(args.follow, len(args.entries))
    except ValueError as exc:
        raise SophyInputError(str(exc)) from None
    track = get_track(args.track)
    car = get_car(args.car or track.default_car)
    entries, features = _entries(args.entries, track, args.actor_only)
    res = run_race(track, car, entries, laps=args.laps, reward=load_reward(track.default_reward),
                   features=features, seed=args.seed, record=True, rolling_start=args.rolling_start,
                   stewards=StewardsConfig(enabled=not args.no_stewards))
    out = runs_dir() / "race" / time.strftime("%Y-%m-%d_%H-%M-%S")
    out.mkdir(parents=True, exist_ok=True)
    labels = [f"{e.name}@{k + 1}" for k, e in enumerate(entries)]
    res.cars.to_csv(out / "results.csv", index=False)
    res.incidents.to_csv(out / "incidents.csv", index=False)
    save_replay(out / "replay.npz", res.trace, labels, track.name)
    gap_to_leader(res.gap_s, labels, out / "gap_to_leader.png")
    video = _pictures(args, track, car, res, [e.name for e in entries], follow, out)
    _print_results(res, entries, labels, reference_lap(track, car).lap_time_s)
    print(f"race files: {out}")
    _print_next(track.name, args.entries, video)
    return 0


def _pictures(args, track, car, res, names: list[str], follow, out: Path):
    """The stills (``--still``) and the video the arguments ask for; the video's path, or None."""
    from sophy.reports.race_render import render_race, render_still
    from sophy.sim.reference import reference_lap

    line_m = reference_lap(track, car).offset
    size = (car.length_m, car.width_m)
    for at in args.still:
        path = render_still(track, res.trace, names, out / f"still_{at:g}s.png", at, follow, gap_s=res.gap_s,
                            car_size_m=size, line_m=line_m, laps=args.laps)
        print(f"still: {path}")
    if args.video == "none" or args.no_video:
        return None
    mp4 = args.video == "mp4"
    stats = render_race(track, res.trace, names, out / f"race.{args.video}", args.video, follow,
                        every=1 if mp4 else 2, fps=10 if mp4 else 5, gap_s=res.gap_s, car_size_m=size,
                        line_m=line_m, title={"track": track.name, "car": car.name, "laps": args.laps},
                        results=res.cars)
    print(f"video: {stats.path} ({stats.frames} frames, {stats.frames_per_s:.0f} frames/s to render)")
    return stats.path


def _print_next(track: str, names: list[str], video) -> None:
    """Where the race's video, the champion and the run store are, and what to try next."""
    print("\nwhere things are:")
    if video is not None:
        print(f"  race video:  {video}")
    if "champion" in names:
        print(f"  champion:    models:/sophy-{track}@champion (MLflow model registry)")
    print("  runs:        sophy ui  (MLflow at http://127.0.0.1:5000: every run, its metrics, the champion)")
    print("next:")
    print(f"  sophy race --track {track} --laps 2 ai ai ai champion --video mp4   (the champion from the back)")
    print(f"  sophy tracks show {track}                                       (the track, its AI and teacher)")
    print("  sophy train -m seed=0,1 trainer.max_minutes=10                    (a sweep of two seeds)")


def _print_results(res, entries: list, labels: list[str], ref_s: float) -> None:
    """The results table, the stewards' log, each car's penalties and warnings, and each
    policy's lap and incidents."""
    print(res.cars.sort_values("place").to_string(index=False))
    if not res.incidents.empty:
        print("stewards:")
        print(res.incidents[["time_s", "car", "incident", "decision"]].to_string(index=False))
    for label, row in zip(labels, res.cars.itertuples()):
        print(f"{label}: place {row.place} after penalties (on the road {row.road_place}), "
              f"{row.penalties} penalties (+{row.penalty_s:.1f} s), {row.warnings} warnings")
    for label, entry, row in zip(labels, entries, res.cars.itertuples()):
        if entry.policy is None:
            continue
        lap = f"{row.best_lap_s:.2f} s = {row.best_lap_s / ref_s:.3f}x" if np.isfinite(row.best_lap_s) else "none"
        print(f"{label}: best clean lap {lap} (reference {ref_s:.2f} s), {row.off_course_s:.1f} s off course, "
              f"{row.collisions} collisions ({row.at_fault_collisions} at fault), {row.clean_passes} clean passes, "
              f"{'finished' if row.finished else 'retired' if row.retired else 'did not finish'}")


def _entries(names: list[str], track, actor_only: bool = False) -> tuple[list, object]:
    """One race entry per name ('ai', 'champion', a checkpoint path or MLflow URI; a checkpoint
    named twice is loaded once), and the features the policies were trained with."""
    from sophy.reports.run_store import local_path
    from sophy.race import Entry, load_racer

    entries, features, cache = [], None, {}

    for e in names:
        if e == "ai":
            entries.append(Entry("builtin_ai"))
            continue
        label = e
        if e == "champion":
            e = f"models:/sophy-{track.name}@champion"
        if e not in cache:
            cache[e], fc = load_racer(local_path(e), actor_only=actor_only)
            if features is not None and fc != features:
                raise SophyInputError(f"{e}: trained with other features than the other checkpoints")
            features = fc
        name = label if "/" not in label else (Path(e).parent.name if Path(e).name == "checkpoint.pt" else Path(e).name)
        entries.append(Entry(name, cache[e]))
    return entries, features
