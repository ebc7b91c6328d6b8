"""The built-in AI's own limit, learned on its own laps.

The reference lap's speed profile is a point-mass bound (:mod:`sophy.sim.reference`): it knows the
tyres' grip but not what their slip costs, nor how a car at 10 Hz holds a fast direction change.
So at pace 1.0 the AI slides through some corners and has margin left in others. Like dandroid's
speed factors and berniw's SegLearn (TORCS), the AI learns one factor per sector on its own
practice laps:

- **Sectors** (:func:`sectors`): the lap cut at the reference profile's speed maxima, so that
  each sector holds one braking zone, its corner and the exit; a sector shorter than
  ``MIN_SECTOR_M`` joins the one before.
- **The profile** (:func:`limit_speed`): the reference's passes (cornering limit, then
  acceleration and braking on the friction ellipse) with each sector's cornering speed scaled by
  its factor, so that a corner's braking point moves with its speed. Factors of 1 give the
  reference profile exactly.
- **Practice** (:func:`practice`): AI cars with their skill noise (pace and line), one to a ghost
  world, drive a flying lap from the fastest point; per car and sector the time and the faults
  (two tyres past the kerb, a wall, or side-slip past ``SLIDE_RAD``).
- **Learning** (:func:`learn_limit`): rounds of a coordinate search on every sector at once. A
  round drives the present factors and, for each group of non-adjacent sectors, the factors moved
  by ``+step`` and ``-step``; each sector keeps the move that gives the least time over itself and
  the next sector (where a corner's exit speed pays), with ``FAULT_S`` seconds for each fault. A
  sector that faults is lowered whatever the times say. The steps halve over the rounds. A last
  check on fresh noise lowers any sector that still faults.

:func:`ai_limit` takes the limit the repository ships for a track and car (``conf/ai_limit/``,
written by ``python bench/ai_limits.py --write``), or learns it and caches it per track, car and
``VERSION`` (``runs/cache/ai_limit/``), and keeps it in memory; :class:`~sophy.sim.ai.BuiltinAI` drives this profile unless given another. The
reference lap itself stays the point-mass bound.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from sophy.core.paths import CONF_DIR, runs_dir, write_cache_text
from sophy.sim.ai.driver import BuiltinAI
from sophy.sim.car import CarParams
from sophy.sim.reference import ReferenceLap, cache_key, reference_lap, speed_profile
from sophy.sim.track import Track
from sophy.sim.world import STEP_DT, World

VERSION = 1  # part of the cache entry: a change to the AI or to the learning rebuilds it
PRACTICE_PACE = 1.0  # the pace the factors are learned at: the AI's limit
#: The paces a teacher is tried at, fastest first (fractions of the speed profile).
PACES = (1.0, 0.99, 0.98, 0.97, 0.96, 0.95, 0.94, 0.92, 0.90, 0.85, 0.80)
STEPS = (0.04, 0.04, 0.04, 0.02, 0.02, 0.02, 0.02, 0.01, 0.01, 0.01, 0.01, 0.01)  # the factor moves tried, round by round
FACTOR_RANGE = (0.7, 1.15)
NOISE_CARS = 4  # practice cars per setting, each with its own skill noise (the same across settings)
CHECK_CARS = 6  # cars of the last check, on fresh noise
CHECK_ROUNDS = 4  # the most rounds of lowering a sector that faults in the last check
SLIDE_RAD = math.radians(8.0)  # side-slip past this is a slide
FAULT_S = 5.0  # a fault costs this many seconds in a sector's score
MIN_SECTOR_M = 80.0
RUN_UP_M = 400.0  # the practice cars launch up to this far before the timed lap
MIN_GAIN_S = 0.005  # a move must gain this much (summed over the practice cars) to be kept
LOST_S = 60.0  # the score of a sector a practice car never finished


@dataclasses.dataclass(frozen=True)
class AILimit:
    """The AI's learned limit for a (track, car): per point the sector and the speed profile
    (m/s) that pace scales, per sector the factor; the practice history, round by round."""

    track: str
    car: str
    sector: np.ndarray  # per track point
    factors: np.ndarray  # per sector
    speed: np.ndarray  # per track point
    history: tuple[dict, ...] = ()


def sectors(track: Track, ref: ReferenceLap) -> np.ndarray:
    """Each track point's sector: the lap cut at the reference profile's speed maxima (sector 0
    starts at the fastest point), a sector shorter than MIN_SECTOR_M joined to the one before."""
    v = ref.speed
    n = len(v)
    start = int(np.argmax(v))
    order = np.roll(np.arange(n), -start)
    vo = v[order]
    peaks = [0] + [i for i in range(1, n - 1) if vo[i] >= vo[i - 1] and vo[i] > vo[i + 1]]
    cuts: list[int] = []
    for p in peaks:
        if not cuts or (p - cuts[-1]) * track.ds_m >= MIN_SECTOR_M:
            cuts.append(p)
    if len(cuts) > 1 and (n - cuts[-1]) * track.ds_m < MIN_SECTOR_M:
        cuts.pop()  # the last sector is too short: it joins the one before
    sid = np.empty(n, np.int64)
    sid[order] = np.searchsorted(cuts, np.arange(n), side="right") - 1
    return sid


def sector_starts(sector: np.ndarray) -> np.ndarray:
    """Each sector's first track point, in sector order."""
    first = np.flatnonzero(sector != np.roll(sector, 1))
    return first[np.argsort(sector[first])] if len(first) else np.zeros(1, np.int64)


def limit_speed(track: Track, car: CarParams, ref: ReferenceLap, sector: np.ndarray,
                factors: np.ndarray) -> np.ndarray:
    """The speed profile (m/s per track point) with each sector's cornering speed scaled by its factor."""
    scale = np.asarray(factors, np.float64)[sector]
    speed, _, _ = speed_profile(ref.curvature, ref.path_ds, track.slope, car, corner_scale=scale)
    return speed


def practice(track: Track, car: CarParams, ref: ReferenceLap, profiles: np.ndarray, sector: np.ndarray,
             cars: int = NOISE_CARS, seed: int = 0, pace: float | np.ndarray = PRACTICE_PACE
             ) -> tuple[np.ndarray, np.ndarray]:
    """Flying practice laps of every profile of ``profiles[P, points]`` (at ``pace``, one for all
    or one per profile), by ``cars`` AI cars each (car r draws the same skill noise under every
    profile): the sector times ``[P, cars, S]``
    (s; nan where a car never got there) and the faults ``[P, cars, S]``, in sector order from
    the fastest point."""
    n_prof, n_sec = len(profiles), int(sector.max()) + 1
    paces = np.broadcast_to(np.asarray(pace, np.float64), (n_prof,))
    world = World(track, car, n_prof * cars, 1)
    world.ghost[:] = True
    # The lap is timed from the fastest point; the cars launch RUN_UP_M before it, on the
    # straightest point there, along the racing line, so that they arrive settled.
    i0 = int(np.argmax(ref.speed))
    s0 = float(track.s[i0])
    back = (i0 - np.arange(1, max(int(RUN_UP_M / track.ds_m), 2))) % track.n_points
    il = int(back[np.argmin(np.abs(ref.curvature[back]))])
    run_up = (s0 - float(track.s[il])) % track.length_m
    heading = (ref.heading[il] - track.heading[il] + np.pi) % (2 * np.pi) - np.pi
    launch = np.repeat(paces * profiles[:, il], cars)
    world.reset(np.ones((world.n_worlds, 1), bool), s=float(track.s[il]), lateral=float(ref.offset[il]),
                speed=launch[:, None], heading_offset=float(heading))
    ai = BuiltinAI(world, pace=float(paces.max()), ref=ref, speed=profiles, profile=np.repeat(np.arange(n_prof), cars), seed=seed)
    noise = np.random.default_rng(seed)
    ai.pace[:] = np.clip(np.repeat(paces, cars) + np.tile(ai.skill_std * noise.standard_normal(cars), n_prof), 0.1, 1.05)
    ai.line_bias[:] = np.tile(ai.line_std_m * noise.standard_normal(cars), n_prof)
    # Stations: each sector's start, as a distance from the fastest point, and the lap's end.
    starts = (track.s[sector_starts(sector)] - s0) % track.length_m
    starts[0] = 0.0
    order = np.argsort(starts)
    stations = np.append(starts[order], track.length_m)
    st = world.state
    d0 = world.distance_m.copy() + run_up  # the distance at the fastest point
    dist, faults = [world.distance_m - d0], np.zeros((world.n, n_sec))
    limit = int((ref.lap_time_s / paces.min() * 1.5 + 30.0) / STEP_DT)
    for _ in range(limit):
        world.step(ai.actions())
        dist.append(world.distance_m - d0)
        beta = np.abs(np.arctan2(st.vy, np.maximum(st.vx, 1.0)))
        lap = world.distance_m - d0
        bad = ((st.tyre_out.sum(1) >= 2) | world.wall_contact | (beta > SLIDE_RAD)) & (lap >= 0) & (
            lap < track.length_m)
        here = sector[st.track_index]
        np.add.at(faults, (np.flatnonzero(bad), here[bad]), 1.0)
        if np.all(lap >= track.length_m):
            break
    d = np.asarray(dist)
    t = np.arange(len(d)) * STEP_DT
    times = np.full((world.n, n_sec), np.nan)
    for c in range(world.n):
        reach = np.maximum.accumulate(d[:, c])
        at = np.interp(stations, reach, t, right=np.nan)
        at[stations > reach[-1]] = np.nan
        times[c, order] = np.diff(at)
    faults = (faults > 0).astype(np.float64)
    return times.reshape(n_prof, cars, n_sec), faults.reshape(n_prof, cars, n_sec)


def _scores(times: np.ndarray, faults: np.ndarray) -> np.ndarray:
    """Per profile and sector ``[P, S]``: the time over the sector and the next, summed over the
    cars, with FAULT_S a fault and LOST_S for a sector a car never finished. A car counts for a
    sector only where it reached the sector's start under every profile: a car that crashed
    earlier says nothing about it."""
    lost = np.isnan(times)
    per = np.where(lost, LOST_S, times) + FAULT_S * faults
    pair = per + np.roll(per, -1, axis=2)
    reached = ~np.concatenate([np.zeros_like(lost[:, :, :1]), lost[:, :, :-1]], axis=2)
    counts = reached.all(axis=0)  # [cars, S]
    return (pair * counts[None]).sum(axis=1)


def learning_round(track: Track, car: CarParams, ref: ReferenceLap, sector: np.ndarray, factors: np.ndarray,
                   step: float, seed: int = 0) -> tuple[np.ndarray, dict, float]:
    """One round of the search from ``factors``: the new factors, the round's record, and the
    present factors' cost (their practice lap summed over the cars, with the faults' seconds)."""
    n_sec = len(factors)
    groups = 2 if n_sec % 2 == 0 else 3  # no two adjacent sectors (the lap wraps) move together
    group = np.arange(n_sec) % groups
    if n_sec % 2:
        group[-1] = 2
    settings = [factors]
    for sign in (1.0, -1.0):
        for g in range(groups):
            settings.append(np.clip(factors + sign * step * (group == g), *FACTOR_RANGE))
    profiles = np.stack([limit_speed(track, car, ref, sector, f) for f in settings])
    times, faults = practice(track, car, ref, profiles, sector, seed=seed)
    score = _scores(times, faults)
    cost = 0.5 * score[0].sum()  # each sector is scored twice (itself and the one before): half is the lap
    cols = np.arange(n_sec)
    up, down, base = score[1 + group, cols], score[1 + groups + group, cols], score[0]
    new = factors.copy()
    better = np.minimum(up, down) < base - MIN_GAIN_S
    new[better] = np.where(up < down, factors + step, factors - step)[better]
    # A sector that faulted comes down, whatever the times say.
    faulted = faults[0].sum(0) > 0
    new[faulted] = np.minimum(new[faulted], factors[faulted] - step)
    return np.clip(new, *FACTOR_RANGE), _round_record(step, factors, times[0], faults[0]), cost


def learn_limit(track: Track, car: CarParams, ref: ReferenceLap | None = None, seed: int = 0,
                steps: tuple[float, ...] = STEPS) -> AILimit:
    """Learn the AI's speed factors on its own practice laps (the module docstring says how)."""
    ref = ref or reference_lap(track, car)
    sector = sectors(track, ref)
    n_sec = int(sector.max()) + 1
    factors = np.ones(n_sec)
    history = []
    best_cost, best_factors = np.inf, factors
    for rnd, step in enumerate(steps):
        new, record, cost = learning_round(track, car, ref, sector, factors, step, seed=seed + rnd)
        history.append({"round": rnd, **record})
        if cost < best_cost:
            best_cost, best_factors = cost, factors
        factors = new
    # The best setting driven, then the last check on fresh noise: a sector that still faults
    # comes down.
    factors = best_factors
    for k in range(CHECK_ROUNDS):
        profile = limit_speed(track, car, ref, sector, factors)[None]
        times, faults = practice(track, car, ref, profile, sector, cars=CHECK_CARS, seed=seed + 1000 + k)
        history.append({"round": len(steps) + k, **_round_record(0.0, factors, times[0], faults[0])})
        faulted = (faults[0].sum(0) > 0) | np.isnan(times[0]).any(0)
        if not faulted.any():
            break
        factors = np.clip(factors - steps[-1] * 2 * faulted, *FACTOR_RANGE)
    # The learned factors must give a faster clean lap than the reference's own profile, each at
    # its fastest clean pace of PACES, or the reference's is kept.
    if _best_clean_lap(track, car, ref, sector, factors, seed) >= _best_clean_lap(track, car, ref, sector,
                                                                                 np.ones(n_sec), seed):
        factors = np.ones(n_sec)
    speed = limit_speed(track, car, ref, sector, factors)
    return AILimit(track.name, car.name, sector, factors, speed, tuple(history))


def _best_clean_lap(track: Track, car: CarParams, ref: ReferenceLap, sector: np.ndarray, factors: np.ndarray,
                    seed: int) -> float:
    """The mean practice lap (s) at the fastest of PACES where CHECK_CARS cars drive ``factors``
    with no fault (inf if none)."""
    profile = limit_speed(track, car, ref, sector, factors)
    times, faults = practice(track, car, ref, np.repeat(profile[None], len(PACES), 0), sector, cars=CHECK_CARS,
                             seed=seed + 2000, pace=np.asarray(PACES))
    clean = (faults.sum(axis=(1, 2)) == 0) & ~np.isnan(times).any(axis=(1, 2))
    return float(times[int(np.argmax(clean))].sum(1).mean()) if clean.any() else float("inf")


def _round_record(step: float, factors: np.ndarray, times: np.ndarray, faults: np.ndarray) -> dict:
    laps = times.sum(1)
    return {"step": step, "lap_s": float(np.mean(laps)), "faults": int(faults.sum()),
            "factors": [round(float(f), 4) for f in factors]}


_MEMO: dict[str, AILimit] = {}


def shipped_path(track: Track, car: CarParams) -> Path:
    """Where the repository ships a learned limit for a (track, car): ``conf/ai_limit/``."""
    return CONF_DIR / "ai_limit" / f"{track.name}_{car.name}.json"


def to_entry(limit: AILimit, track: Track, car: CarParams) -> dict:
    """A limit as JSON: the sectors by their first points (in sector order), the factors, the
    practice history, and the key and version it holds for."""
    return {"key": cache_key(track, car), "version": VERSION, "starts": [int(i) for i in sector_starts(limit.sector)],
            "factors": [float(f) for f in limit.factors], "history": list(limit.history)}


def from_entry(entry: dict, track: Track, car: CarParams, ref: ReferenceLap) -> AILimit | None:
    """The limit of a JSON entry, or None if it was learned for another track, car or version."""
    if entry.get("key") != cache_key(track, car) or entry.get("version") != VERSION:
        return None
    starts = np.asarray(entry["starts"], np.int64)
    factors = np.asarray(entry["factors"], np.float64)
    if len(factors) != len(starts):
        return None
    ids = np.empty(track.n_points, np.int64)
    for i, s in enumerate(starts):
        end = starts[(i + 1) % len(starts)]
        span = np.arange(s, end if end > s else end + track.n_points) % track.n_points
        ids[span] = i
    return AILimit(track.name, car.name, ids, factors, limit_speed(track, car, ref, ids, factors),
                   tuple(entry.get("history", ())))


def ai_limit(track: Track, car: CarParams, use_disk: bool = True) -> AILimit:
    """The AI's learned limit for ``(track, car)``: from memory, the one the repository ships
    (``conf/ai_limit/``), the disk cache, or learned now (tens of seconds on a road course).
    The shipped limits make the AI the same on every machine: learning compares noisy lap times,
    and another CPU's rounding can tip a comparison."""
    key = f"{cache_key(track, car)}_v{VERSION}"
    if key in _MEMO:
        return _MEMO[key]
    ref = reference_lap(track, car)
    path = runs_dir() / "cache" / "ai_limit" / f"{key}.json"
    limit = None
    for source in (shipped_path(track, car), path) if use_disk else ():
        try:
            limit = from_entry(json.loads(source.read_text()), track, car, ref)
        except (OSError, KeyError, ValueError, TypeError, IndexError):
            limit = None  # absent, stale or corrupt: the next source, or learned again
        if limit is not None:
            break
    if limit is None:
        limit = learn_limit(track, car, ref)
        if use_disk:
            write_cache_text(path, json.dumps(to_entry(limit, track, car)))
    _MEMO[key] = limit
    return limit
