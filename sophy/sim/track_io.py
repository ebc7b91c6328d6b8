"""Tracks from files: a centre-line CSV (and its sidecar YAML), a YAML spec, and the registry of
named tracks under ``conf/track/``."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from sophy.core.errors import TrackError
from sophy.core.paths import CONF_DIR
from sophy.sim.track import Section, Track
from sophy.sim.track_build import build_from_segments, elevation_profile, smooth_periodic


#: A CSV centre line whose ends are further apart than this many track widths is open, not a loop.
OPEN_GAP_WIDTHS = 3


def load_csv(path: str | Path, name: str | None = None, ds_m: float = 2.0, **kwargs: Any) -> Track:
    """Load a closed-loop ``x_m,y_m,w_tr_right_m,w_tr_left_m`` CSV (``#`` lines are comments).

    A sidecar ``X.yaml`` next to ``X.csv`` (see :data:`SIDECAR_KEYS`) names sections, sets
    widths, walls and kerbs, and gives an elevation profile; keyword arguments that are not None
    override it.
    """
    path = Path(path)
    name = name or path.stem.lower()
    frac, x, y, wr, wl = _resampled_centre_line(_read_centre_line(path), ds_m)
    n = len(x)
    side = {**read_sidecar(path), **{k: v for k, v in kwargs.items() if v is not None}}
    if side.get("width_m") is not None:
        wl = wr = np.full(n, float(side["width_m"]) / 2)
    wl = np.full(n, float(side["width_left_m"])) if side.get("width_left_m") is not None else wl
    wr = np.full(n, float(side["width_right_m"])) if side.get("width_right_m") is not None else wr
    common = dict(
        z=elevation_profile(side.get("elevation"), frac, name),
        wall_offset=float(side.get("wall_offset_m", 4.0)), kerb_m=float(side.get("kerb_m", 1.0)),
        grass_grip=float(side.get("grass_grip", 0.6)), default_car=str(side.get("car", "gt3")),
        description=str(side.get("description", f"centre line from {path.name}")),
        ai_pace=float(side.get("ai_pace", 0.88)),
    )
    track = Track(name, x, y, wl, wr, **common)
    sections = _sidecar_sections(track, side, path.name)  # needs the built track's curvature
    return track if sections is None else Track(name, x, y, wl, wr, sections=sections, **common)


def _read_centre_line(path: Path) -> np.ndarray:
    """The CSV's rows ``[x, y, w_right, w_left]``, checked: numeric, positive widths, closed."""
    if not path.is_file():
        raise TrackError(f"track file {str(path)!r} not found")
    rows = []
    for lineno, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split(",")
        if len(parts) < 4:
            raise TrackError(f"{path.name}:{lineno}: expected x_m,y_m,w_tr_right_m,w_tr_left_m")
        try:
            rows.append([float(v) for v in parts[:4]])
        except ValueError:
            raise TrackError(f"{path.name}:{lineno}: non-numeric value in {line!r}") from None
    if len(rows) < 16:
        raise TrackError(f"{path.name}: needs at least 16 rows, got {len(rows)}")
    a = np.array(rows)
    if not np.all(np.isfinite(a)) or np.any(a[:, 2:] <= 0):
        raise TrackError(f"{path.name}: widths must be positive and values finite")
    if np.hypot(*(a[-1, :2] - a[0, :2])) < 1e-3:  # a repeated closing point
        a = a[:-1]
    gap = float(np.hypot(*(a[-1, :2] - a[0, :2])))
    width = float(np.median(a[:, 2] + a[:, 3]))
    if gap > OPEN_GAP_WIDTHS * width:
        raise TrackError(f"{path.name}: the centre line is open: its ends are {gap:.0f} m apart, more than "
                         f"{OPEN_GAP_WIDTHS} track widths ({OPEN_GAP_WIDTHS * width:.0f} m); a track is a closed loop")
    return a


def _resampled_centre_line(a: np.ndarray, ds_m: float) -> tuple[np.ndarray, ...]:
    """Rows resampled uniformly along the closed polyline about every ``ds_m``, x and y lightly
    smoothed: (lap fraction, x, y, width right, width left)."""
    seg = np.hypot(*np.diff(np.vstack([a[:, :2], a[:1, :2]]), axis=0).T)
    if np.any(seg < 1e-6):
        keep = np.concatenate([[True], seg[:-1] >= 1e-6])
        a = a[keep]
        seg = np.hypot(*np.diff(np.vstack([a[:, :2], a[:1, :2]]), axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    total = cum[-1]
    n = max(16, int(round(total / ds_m)))
    u = np.arange(n) * total / n
    closed = np.vstack([a, a[:1]])
    cols = [np.interp(u, cum, closed[:, j]) for j in range(4)]
    # Light smoothing removes the kinks of hand-digitised centre lines.
    w = max(1, int(round(6.0 / (total / n))))
    return u / total, smooth_periodic(cols[0], w), smooth_periodic(cols[1], w), cols[2], cols[3]


#: What a CSV's sidecar YAML may set (all optional).
SIDECAR_KEYS = {
    "description": "a line of text",
    "sections": "[{name, start_m, kind}] in lap order, each running to the next (kind: straight|curve|chicane, default from curvature)",
    "names": "{auto_name: name}: rename automatic sections (turn_3: eau_rouge)",
    "width_m": "total width (m), both sides alike", "width_left_m": "m", "width_right_m": "m",
    "wall_offset_m": "walls this far beyond the tarmac edge (m)", "kerb_m": "kerb width (m)",
    "elevation": "[[lap_fraction, z_m], ...]", "ai_pace": "the built-in AI's share of the reference speed",
    "grass_grip": "grip share off the tarmac", "car": "default car",
}


def read_sidecar(csv_path: Path) -> dict[str, Any]:
    """The sidecar ``X.yaml`` of ``X.csv``, checked ({} when there is none)."""
    side = csv_path.with_suffix(".yaml")
    if not side.is_file():
        return {}
    spec = _read_yaml(side)
    unknown = sorted(set(spec) - set(SIDECAR_KEYS))
    if unknown:
        raise TrackError(f"{side.name}: unknown key(s) {', '.join(unknown)}; known: {', '.join(SIDECAR_KEYS)}")
    return spec


def _sidecar_sections(track: Track, side: dict[str, Any], where: str) -> list[Section] | None:
    """Sections from the sidecar: explicit starts, or renamed automatic ones (None: keep)."""
    if side.get("sections"):
        rows = side["sections"]
        try:
            starts = [(float(r["start_m"]) % track.length_m, str(r["name"]), r.get("kind")) for r in rows]
        except (KeyError, TypeError, ValueError):
            raise TrackError(f"{where}: sidecar sections must be a list of {{name, start_m, kind}}") from None
        if [a for a, _, _ in starts] != sorted(a for a, _, _ in starts):
            raise TrackError(f"{where}: sidecar sections must be in lap order (rising start_m)")
        out = []
        for i, (a, sec_name, kind) in enumerate(starts):
            b = starts[(i + 1) % len(starts)][0]
            if kind is None:
                probe = Section(sec_name, "curve", a, b).contains(track.s, track.length_m)
                kind = "straight" if np.abs(track.curvature[probe]).mean() < 1 / 600 else "curve"
            out.append(Section(sec_name, str(kind), a, b))
        return out
    if side.get("names"):
        names = {str(k): str(v) for k, v in dict(side["names"]).items()}
        missing = sorted(set(names) - set(track.section_names()))
        if missing:
            raise TrackError(f"{where}: sidecar names sections the track does not have: {', '.join(missing)}")
        return [dataclasses.replace(sec, name=names.get(sec.name, sec.name)) for sec in track.sections]
    return None





# ---------------------------------------------------------------------- registry
#: Track configs that are templates to fill in, not tracks (``csv``: track=<file>.csv).
TEMPLATES = ("csv",)


def _named() -> list[str]:
    return sorted(p.stem for p in (CONF_DIR / "track").glob("*.yaml") if p.stem not in TEMPLATES)


def track_names() -> list[str]:
    """The tracks the repository defines whole (segments, or a CSV of its own)."""
    return [n for n in _named() if circuit_of(n) is None]


def circuit_names() -> list[str]:
    """The real circuits named here (shipped in the repository's ``circuits/``)."""
    return [n for n in _named() if circuit_of(n) is not None]


#: The TUM racetrack-database's circuits, by their file names; four are shipped
#: (:data:`~sophy.core.paths.SHIPPED_CIRCUITS_DIR`), ``sophy tracks fetch`` downloads the rest.
TUM_CIRCUITS = ("Austin", "BrandsHatch", "Budapest", "Catalunya", "Hockenheim", "IMS", "Melbourne", "MexicoCity",
                "Montreal", "Monza", "MoscowRaceway", "Norisring", "Nuerburgring", "Oschersleben", "Sakhir",
                "SaoPaulo", "Sepang", "Shanghai", "Silverstone", "Sochi", "Spa", "Spielberg", "Suzuka",
                "YasMarina", "Zandvoort")


_CACHE: dict[str, Track] = {}


def load_track_spec(name: str) -> dict[str, Any]:
    path = CONF_DIR / "track" / f"{name}.yaml"
    if not path.is_file():
        raise TrackError(not_fetched(name) or f"unknown track {name!r}; known tracks: {', '.join(_named())}")
    return _read_yaml(path)


def _read_yaml(path: Path) -> dict[str, Any]:
    try:
        spec = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        first = str(exc).splitlines()[0] if str(exc) else "parse error"
        raise TrackError(f"{path.name}: malformed YAML ({first})") from None
    if not isinstance(spec, dict):
        raise TrackError(f"{path.name}: expected a mapping at the top level")
    return spec


def build_track(spec: dict[str, Any], name: str | None = None) -> Track:
    """Build from a config mapping: ``geometry.segments`` or ``geometry.csv``."""
    name = str(spec.get("name", name or "track"))
    geom = spec.get("geometry", spec)
    if not isinstance(geom, dict):
        raise TrackError(f"track {name!r}: 'geometry' must be a mapping")
    merged = {**{k: v for k, v in spec.items() if k != "geometry"}, **geom}
    if "csv" in geom or "circuit" in geom:
        csv = circuit_path(name, str(geom["circuit"])) if "circuit" in geom else Path(str(geom["csv"]))
        if not csv.is_absolute():
            csv = CONF_DIR / "track" / csv
        keys = ("description", "kerb_m", "wall_offset_m", "width_m", "width_left_m", "width_right_m",
                "elevation", "ai_pace", "grass_grip")
        return load_csv(csv, name=name, car=spec.get("car"), **{k: merged.get(k) for k in keys})
    return build_from_segments(merged, name)


def circuit_path(track: str, circuit: str) -> Path:
    """The CSV of a real circuit (``geometry.circuit``: its name in the TUM racetrack-database):
    the shipped one, else one ``sophy tracks fetch`` put in the circuits folder; a missing one is
    a one-line TrackError that says how to get it."""
    from sophy.core.paths import SHIPPED_CIRCUITS_DIR, circuits_dir

    for folder in (SHIPPED_CIRCUITS_DIR, circuits_dir()):
        if (folder / f"{circuit}.csv").is_file():
            return folder / f"{circuit}.csv"
    raise TrackError(f"track {track!r}: its centre line {circuit}.csv is neither in {SHIPPED_CIRCUITS_DIR} nor in "
                     f"{circuits_dir()}; `sophy tracks fetch {circuit}` downloads it (TUM racetrack-database, LGPL-3.0)")


def circuit_of(name: str) -> str | None:
    """The TUM circuit a named track is built from, or None for the tracks defined here."""
    path = CONF_DIR / "track" / f"{name}.yaml"
    if not path.is_file():
        return None
    geom = _read_yaml(path).get("geometry") or {}
    return str(geom["circuit"]) if isinstance(geom, dict) and "circuit" in geom else None


def tum_name(name: str) -> str | None:
    """A TUM database circuit's file name for ``name`` in any case (``austin``: ``Austin``), or None."""
    return {c.lower(): c for c in TUM_CIRCUITS}.get(str(name).lower())


def shipped_circuits() -> set[str]:
    """The TUM circuits the repository ships (:data:`~sophy.core.paths.SHIPPED_CIRCUITS_DIR`)."""
    from sophy.core.paths import SHIPPED_CIRCUITS_DIR

    return {p.stem for p in SHIPPED_CIRCUITS_DIR.glob("*.csv")}


def fetched_circuit(name: str) -> Path | None:
    """The CSV of a TUM circuit that ``sophy tracks fetch`` downloaded (by its database name, in
    any case: ``austin``, ``Austin``), or None."""
    from sophy.core.paths import circuits_dir

    tum = tum_name(name)
    path = circuits_dir() / f"{tum}.csv" if tum else None
    return path if path is not None and path.is_file() else None


def not_fetched(name: str) -> str | None:
    """The one-line reason a TUM circuit's name is not a track yet (neither shipped nor
    fetched), or None."""
    tum = tum_name(name)
    if tum is None or tum in shipped_circuits() or fetched_circuit(name) is not None:
        return None
    return (f"track {name!r}: a circuit of the TUM racetrack-database not fetched yet; "
            f"`sophy tracks fetch {tum.lower()}` downloads it (LGPL-3.0)")


def get_track(name_or_path: str) -> Track:
    """A track by config name (``conf/track/NAME.yaml``), a fetched TUM circuit's name, or from a
    ``.csv``/``.yaml`` path."""
    key = str(name_or_path)
    if key in _CACHE:
        return _CACHE[key]
    path = Path(key)
    if path.suffix.lower() == ".csv":
        track = load_csv(path)
    elif path.suffix.lower() in (".yaml", ".yml"):
        if not path.is_file():
            raise TrackError(f"track file {key!r} not found")
        track = build_track(_read_yaml(path), path.stem)
    elif key not in _named() and (fetched := fetched_circuit(key)) is not None:
        track = load_csv(fetched, name=key.lower())
    else:
        track = build_track(load_track_spec(key), key)
    _CACHE[key] = track
    return track
