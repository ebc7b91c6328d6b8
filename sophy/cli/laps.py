"""``sophy laps CHECKPOINT|RUN [--against teacher|reference] [--track T]``: where a lap gains and loses.

    sophy laps runs/train/<stamp>                 # the run's best clean policy (else its latest)
    sophy laps runs/.../checkpoints/epoch_0040 --actor-only

One flying lap of the checkpoint's deployed driver (the hybrid of a proposal run) beside the
teacher's (the built-in AI without skill noise at the pace the run trained with) and the
reference lap: a PNG of speed against distance with the gap in time, and a table of the section
times and deltas, under ``runs/laps/<stamp>/`` (``laps.png``, ``sections.csv``, ``laps.json``).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from sophy.cli.args import Parser
from sophy.core.paths import runs_dir


def run(argv: list[str]) -> int:
    p = Parser(prog="sophy laps")
    p.add_argument("target", help="a checkpoint file or folder, a run folder, or an MLflow model URI")
    p.add_argument("--against", choices=("teacher", "reference"), default="teacher",
                   help="the lap the table's first delta and the gap plot lead with")
    p.add_argument("--track", default=None, help="the track (default: the one the checkpoint trained on)")
    p.add_argument("--actor-only", action="store_true", help="a proposal run's actor alone, not the hybrid")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)

    import numpy as np

    from sophy.reports.lap_plots import lap_telemetry
    from sophy.reports.run_store import local_path
    from sophy.selection.laps import checkpoint_laps, checkpoint_of, gains_and_losses, gap_s, section_table
    from sophy.sim.track_io import get_track

    target = args.target if args.target.startswith(("models:/", "runs:/")) else str(checkpoint_of(args.target))
    path = local_path(target)
    found = checkpoint_laps(path, get_track(args.track) if args.track else None, args.actor_only, args.seed)
    track, car, laps, kind = found.track, found.car, found.laps, found.kind
    table = section_table(track, laps)
    others = [args.against] + [n for n in ("teacher", "reference") if n != args.against]
    stations = np.linspace(0.0, track.length_m, 600)
    gaps = {name: gap_s(laps, name, stations) for name in others}
    out = runs_dir() / "laps" / time.strftime("%Y-%m-%d_%H-%M-%S")
    out.mkdir(parents=True, exist_ok=True)
    title = f"{track.name} / {car.name}: {Path(path).parent.name if Path(path).is_file() else Path(path).name} ({kind})"
    lap_telemetry(laps, gaps, stations, [(s.name, s.s_start) for s in track.sections], out / "laps.png", title)
    table.to_csv(out / "sections.csv", index=False)
    summary = {"track": track.name, "car": car.name, "checkpoint": str(path), "driver": kind,
               **{f"{n}_lap_s": (None if not np.isfinite(lap.lap_s) else round(lap.lap_s, 3)) for n, lap in laps.items()},
               "driver_clean": laps["driver"].clean, **gains_and_losses(table)}
    (out / "laps.json").write_text(json.dumps(summary, indent=1))
    print(table.to_string(index=False))
    for name in ("driver", "teacher", "reference"):
        lap = laps[name]
        print(f"{name:>9}: {lap.lap_s:.3f} s" + ("" if lap.clean or name == "reference" else " (not clean)"))
    gains = ", ".join(f"{g['section']} {g['delta_teacher_s']:+.3f} s" for g in summary["gains"]) or "none"
    print(f"gains most on the teacher in: {gains}")
    print(f"laps files: {out}")
    return 0
