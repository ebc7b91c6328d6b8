"""``sophy tracks list|show|fetch``: track layouts, sections, reference laps and maps. The real
circuits Monza, Suzuka, Silverstone and Spa are shipped (the repository's ``circuits/``); ``fetch``
downloads the rest of the TUM racetrack-database (LGPL-3.0) into
:func:`~sophy.core.paths.circuits_dir` (docs/tracks.md)."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from rich.console import Console
from rich.table import Table

from sophy.cli.args import Parser as _Parser
from sophy.core.errors import SophyInputError
from sophy.core.paths import CIRCUITS_URL, SHIPPED_CIRCUITS_DIR, circuits_dir, runs_dir
from sophy.sim.car import car_names, get_car
from sophy.sim.reference import reference_lap
from sophy.sim.track_io import (TUM_CIRCUITS, circuit_names, fetched_circuit, get_track, load_csv, shipped_circuits,
                                 track_names, tum_name)

NOTICE = """# Circuits from the TUM racetrack-database

These centre lines and widths are from the TUM racetrack-database
(https://github.com/TUMFTM/racetrack-database), licensed LGPL-3.0: centre lines from
OpenStreetMap, widths from satellite images. `sophy tracks fetch` downloaded them here,
unmodified; sophy reads them as data.
"""


def run(argv: list[str]) -> int:
    parser = _Parser(prog="sophy tracks")
    sub = parser.add_subparsers(dest="action", required=True)
    sub.add_parser("list", help="list the tracks")
    fetch = sub.add_parser("fetch", help="download more of the TUM racetrack-database's circuits (LGPL-3.0)")
    fetch.add_argument("circuits", nargs="*",
                       help=f"which, by database name (default: all not shipped); one of {', '.join(TUM_CIRCUITS)}")
    fetch.add_argument("--from", dest="source", default=None, metavar="DIR",
                       help="copy them from a folder (a clone's tracks/) instead of downloading")
    show = sub.add_parser("show", help="show one track")
    show.add_argument("track", help="a track name or a .csv/.yaml file")
    show.add_argument("--car", action="append", help="cars to time (default: all)")
    show.add_argument("--ai", action="store_true",
                      help="also race 4 built-in AI cars for 2 laps: valid laps, wall contact, best AI lap / reference")
    args = parser.parse_args(argv)
    console = Console(width=max(100, Console().width))
    if args.action == "fetch":
        return _fetch(args.circuits or [c for c in TUM_CIRCUITS if c not in shipped_circuits()], args.source)
    return _list(console) if args.action == "list" else _show(console, args)


def _fetch(names: list[str], source: str | None) -> int:
    """Each circuit's CSV into the circuits folder, checked as a track before it lands there."""
    unknown = [n for n in names if tum_name(n) is None]
    if unknown:
        raise SophyInputError(f"not in the TUM racetrack-database: {', '.join(unknown)}; "
                              f"its circuits: {', '.join(TUM_CIRCUITS)}")
    if source is not None and not Path(source).is_dir():
        raise SophyInputError(f"--from {source}: not a folder")
    out = circuits_dir()
    for tum in dict.fromkeys(tum_name(n) for n in names):
        if tum in shipped_circuits():
            print(f"{tum.lower()}: shipped in {SHIPPED_CIRCUITS_DIR} (sophy train track={tum.lower()})")
            continue
        with tempfile.TemporaryDirectory() as tmp:
            part = Path(tmp) / f"{tum}.csv"
            if source is not None:
                if not (Path(source) / f"{tum}.csv").is_file():
                    raise SophyInputError(f"--from {source}: no {tum}.csv there")
                shutil.copyfile(Path(source) / f"{tum}.csv", part)
            else:
                _download(os.environ.get("SOPHY_CIRCUITS_URL", CIRCUITS_URL).format(name=tum), part)
            load_csv(part, name=tum.lower())  # a broken file is an error here, not a half-made track
            out.mkdir(parents=True, exist_ok=True)
            (out / "NOTICE.md").write_text(NOTICE)
            shutil.copyfile(part, out / f"{tum}.csv")
        print(f"{tum.lower()}: {out / f'{tum}.csv'} (sophy train track={tum.lower()})")
    if (out / "NOTICE.md").is_file():
        print(f"licence and source: {out / 'NOTICE.md'}")
    return 0


def _download(url: str, path: Path) -> None:
    import urllib.error
    import urllib.request

    try:
        with urllib.request.urlopen(url, timeout=30) as resp:
            path.write_bytes(resp.read())
    except (urllib.error.URLError, OSError, ValueError) as exc:
        reason = getattr(exc, "reason", exc)
        raise SophyInputError(f"cannot download {url} ({reason}); or copy a clone's tracks/ with --from DIR") from None


def _list(console: Console) -> int:
    table = Table(title="tracks")
    for col in ("track", "length (km)", "sections", "default car", "reference lap (s)", "source"):
        table.add_column(col)
    fetched = [c.lower() for c in TUM_CIRCUITS if c not in shipped_circuits() and fetched_circuit(c) is not None]
    for name in track_names() + circuit_names() + fetched:
        track = get_track(name)
        ref = reference_lap(track, get_car(track.default_car))
        source = "fetched (TUM, LGPL-3.0)" if name in fetched else (
            "shipped (TUM, LGPL-3.0)" if name in circuit_names() else "sophy")
        table.add_row(
            name, f"{track.length_m / 1000:.3f}", str(len(track.sections)),
            track.default_car, f"{ref.lap_time_s:.2f}", source,
        )
    console.print(table)
    rest = len(TUM_CIRCUITS) - len(shipped_circuits()) - len(fetched)
    if rest:
        print(f"{rest} more circuits of the TUM racetrack-database: sophy tracks fetch [NAME ...]")
    return 0


def _show(console: Console, args) -> int:
    track = get_track(args.track)
    cars = args.car or car_names()
    default = track.default_car if track.default_car in cars else cars[0]
    sec = Table(title=f"{track.name}: {track.length_m:.0f} m, elevation range {track.elevation_range_m():.0f} m")
    for col in ("section", "kind", "start (m)", "end (m)", f"{default} ref time (s)"):
        sec.add_column(col)
    ref_default = reference_lap(track, get_car(default))
    times = dict(ref_default.section_times(track))
    for s in track.sections:
        sec.add_row(s.name, s.kind, f"{s.s_start:.0f}", f"{s.s_end:.0f}", f"{times[s.name]:.2f}")
    console.print(sec)
    laps = Table(title="reference laps (minimum-curvature line, quasi-steady-state speed)")
    for col in ("car", "flying lap (s)", "standing lap (s)", "top (km/h)", "slowest (km/h)", "line at width limit"):
        laps.add_column(col)
    for name in cars:
        ref = reference_lap(track, get_car(name))
        mark = " (default)" if name == track.default_car else ""
        laps.add_row(
            name + mark, f"{ref.lap_time_s:.2f}", f"{ref.standing_lap_time_s:.2f}",
            f"{ref.top_speed_kph:.0f}", f"{ref.min_speed_kph:.0f}", f"{ref.at_limit_share:.0%}",
        )
    console.print(laps)
    crossings = track.crossings()
    print("crossings: " + ("; ".join(f"s = {a:.0f} m passes over s = {b:.0f} m" for a, b in crossings)
                           if crossings else "none") + " (cars touch only when close along the track)")
    if args.ai:
        from sophy.scenarios.ai_check import check_ai_laps

        c = check_ai_laps(track, get_car(default))
        verdict = "valid" if c.ok else "NOT valid"
        print(f"built-in AI ({c.cars} cars, {c.laps} laps, {default}, ai_pace {c.ai_pace}): {verdict}; laps "
              f"{min(c.laps_completed)}, invalid laps {c.invalid_laps}, wall contact {c.wall_contact_s:.1f} s, "
              f"off course {c.off_course_s:.1f} s, best AI lap {c.best_lap_s:.2f} s = {c.pace_ratio:.3f}x reference")
    from sophy.scenarios.teacher import fastest_clean_pace

    teacher = fastest_clean_pace(track, get_car(default))
    if teacher.lap_s == teacher.lap_s:
        print(f"teacher ({default}): the built-in AI at pace {teacher.pace:.2f}, its fastest clean pace: "
              f"{teacher.lap_s:.2f} s = {teacher.ratio:.3f}x reference (the bar a learned driver must beat)")
    else:
        print(f"teacher ({default}): no pace down to {teacher.pace:.2f} laps cleanly")
    from sophy.reports.track_map import plot_track_map

    path = plot_track_map(track, ref_default, runs_dir() / "tracks" / f"{track.name}.png")
    print(f"map: {path}")
    return 0
