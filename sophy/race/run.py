"""Races between checkpoints and the built-in AI: the unit of the filter, n-athlon and round robin.

One race is one world. The entries take a staggered grid in order (two by two, rows 8 m apart,
the second column half a row back) for a standing start, or roll off it at ``rolling_start``
times the reference speed. A car leaves the field when it takes the flag (``laps`` laps after
its first line crossing) and retires (DNF) when it has gained less than ``RETIRE_M`` in
``retire_after_s``: it is parked out of contacts either way. The race ends when every car has
finished or retired, or at ``time_limit_s``. The stewards (:mod:`sophy.race.stewards`)
judge every step; the places are after their penalties (finishers by race time plus penalties,
the rest by distance), and ``road_place`` is the order as driven. Every policy drives its own
cars with one batched exploit pass per step; AI entries use the built-in AI at its track pace.
The statistics are :mod:`sophy.env.race_stats`'s.

Every race draws its own randomness from its ``seed``, so the races of a bench, of selection
and of the round robin differ while one seed replays one race exactly: each AI car's skill (its
pace, ``skill_std`` about the entry's, and its line bias), and on a grid start each car's
launch (``LAUNCH_JITTER_M`` along and across the track). The policies drive their mean action,
as in the paper's races, so what differs for them is the field they meet.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from sophy.agent.policy import Policy
from sophy.scenarios.hybrid import HybridDriver, bind, drive, load_driver
from sophy.env.features import FeatureConfig
from sophy.env.rewards import RewardConfig
from sophy.scenarios.launch import staggered_grid as grid_positions  # the race grid
from sophy.race.lineup import Lineup, Race
from sophy.env.race_stats import LeaderClock, RaceStats, standings
from sophy.race.stewards import Stewards, StewardsConfig, adjusted_standings
from sophy.sim.car import CarParams
from sophy.sim.reference import reference_lap
from sophy.sim.track import Track
from sophy.sim.world import STEP_DT


@dataclass
class Entry:
    name: str  # a label for tables: the checkpoint or "builtin_ai"
    policy: Policy | None = None  # None: the built-in AI (or a PID driver with pid_speed_mps)
    pace: float | None = None  # AI pace (fraction of the reference speed)
    pid_offset_m: float | None = None  # set: a PID driver holding this lateral offset...
    pid_speed_mps: float = 30.0  # ...at this speed


@dataclass
class Launch:
    """Explicit start states (arc length, lateral offset, speed), one per entry."""

    s: np.ndarray
    lateral: np.ndarray
    speed: np.ndarray


@dataclass
class RaceResult:
    cars: pd.DataFrame  # one row per car: entry, grid, place, laps, best_lap_s, ...
    gap_s: np.ndarray  # [steps, cars] time behind the leader (s): since it passed the same distance
    passes_by_section: dict[str, int]
    trace: dict[str, np.ndarray] = field(default_factory=dict)  # x, y, yaw per step for replays
    incidents: pd.DataFrame = field(default_factory=pd.DataFrame)  # the stewards' decisions, in order
    #: Every change of order on the road: step, car, entry, the car's race lap, the section, and
    #: its place before and after (1 = first on the road).
    place_changes: pd.DataFrame = field(default_factory=pd.DataFrame)
    #: [steps, cars]: the car each car ran within FOLLOW_S behind (its index; NONE_AHEAD if none,
    #: NOT_RACING once it has finished or retired). :func:`follow_share` reads it.
    ahead: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.int16))


RETIRE_M = 10.0
#: A car this close behind another (its bumper gap over its own speed, s) is following it.
FOLLOW_S = 1.0
NONE_AHEAD, NOT_RACING = -1, -2
#: Grid-start jitter (m): uniform along the track, and across it, per car and race.
LAUNCH_JITTER_M = (0.5, 0.2)


def load_racer(path: str, actor_only: bool = False) -> tuple[Policy | HybridDriver, FeatureConfig]:
    """The deployed driver of a checkpoint file or folder (the hybrid of a proposal run, its actor
    alone with ``actor_only``; else the policy), and the features it was trained with."""
    from sophy.agent.qr_sac import load_checkpoint
    from sophy.core.config import from_mapping

    policy = load_driver(path, actor_only=actor_only)
    feats = ((load_checkpoint(path).get("extra", {}).get("config") or {}).get("env") or {}).get("features")
    return policy, from_mapping(FeatureConfig, feats, "features") if feats else FeatureConfig()


#: What a recorded race keeps per step and car (for replays and videos): pose, progress, laps.
TRACE_KEYS = {"x": ("state", "x"), "y": ("state", "y"), "yaw": ("state", "yaw"),
              "distance": ("world", "distance_m"), "laps": ("world", "laps_completed"),
              "last_lap": ("world", "last_lap_time"), "penalty_s": ("stewards", "penalty_s"),
              "warnings": ("stewards", "warnings")}


def run_race(
    track: Track,
    car: CarParams,
    entries: list[Entry],
    laps: int = 1,
    reward: RewardConfig | None = None,
    features: FeatureConfig | None = None,
    time_limit_s: float | None = None,
    seed: int = 0,
    record: bool = False,
    start_distance_m: float | None = None,
    launch: Launch | None = None,
    switch: tuple[Policy, float] | None = None,
    rolling_start: float = 0.0,
    retire_after_s: float = 20.0,
    stewards: StewardsConfig | None = None,
) -> RaceResult:
    """``switch=(policy, distance_m)``: every car of the *first* policy entry hands over to
    ``policy`` once it has driven ``distance_m`` (the starter-policy option). ``rolling_start``:
    0 for a standing start, else the grid's speed as a fraction of the reference speed there.
    ``stewards``: their scale (the defaults when None; ``enabled=False`` judges nothing)."""
    n = len(entries)
    if not 1 <= n <= 20:
        raise ValueError("a race takes 1 to 20 cars")
    if not 0.0 <= rolling_start <= 1.0 or retire_after_s <= 0:
        raise ValueError("rolling_start must be in [0, 1] and retire_after_s > 0")
    ref = reference_lap(track, car)
    race = _start(track, car, entries, ref, reward, features, seed, launch, start_distance_m, rolling_start)
    world = race.world
    stats = race.stats
    judges = Stewards(world, stats, ref, stewards, [f"{e.name}@{k + 1}" for k, e in enumerate(entries)])
    start_dist = world.distance_m.copy()
    limit = time_limit_s or (laps * ref.standing_lap_time_s * 1.6 + 30.0)
    flag = _Flag(race, laps, retire_after_s)
    drive = _Drivers(race, entries, switch)
    obs = race.observe()
    gaps, trace = [], {key: [] for key in TRACE_KEYS}
    holders = {"state": world.state, "world": world, "stewards": judges}
    road = _RoadLog(track, world.distance_m, laps, car.length_m)
    clock = LeaderClock(start_dist, steps := int(limit / STEP_DT))
    for t in range(steps):
        obs = race.step(drive.actions(obs)).obs
        judges.update()
        road.count_passes(stats.passes, world.section)
        dist = world.distance_m.copy()
        racing = flag.racing()  # before this step's flag: a car's gap counts up to its finish
        road.follow(world.state.s, race.speed(), racing)
        flag.update(t, dist)
        road.update(t, dist, flag.finished_at, world.section)
        # at the line, every finisher counts as on it: its gap is the time it took the flag after the leader
        gaps.append(clock.update((t + 1) * STEP_DT, np.minimum(dist, flag.finish_m), racing))
        if record:
            for key, (holder, attr) in TRACE_KEYS.items():
                trace[key].append(getattr(holders[holder], attr).copy())
        if not flag.racing().any():
            break
    judges.finish()
    table = _result_table(entries, world, stats, judges, flag.finished_at, flag.retired, start_dist, stats.t * STEP_DT)
    return RaceResult(table, np.array(gaps), road.passes_by_section, {k: np.array(v) for k, v in trace.items()} if record else {},
                      judges.log(), road.table([e.name for e in entries]), road.ahead_array(n))


def car_ahead_within(track: Track, s: np.ndarray, speed_mps: np.ndarray, racing: np.ndarray, car_length_m: float,
                     window_s: float) -> np.ndarray:
    """For each car, the nearest racing car in front of it on the track (a bumper gap over 0) no
    more than ``window_s`` of its own speed away, lapped cars included: its index, or NONE_AHEAD."""
    gap = track.along_gap(s[None, :], s[:, None]) - car_length_m  # [i, j]: j's bumper gap ahead of i
    reach = np.maximum(speed_mps, 1.0)[:, None] * window_s
    near = racing[None, :] & (gap > 0.0) & (gap <= reach)
    np.fill_diagonal(near, False)
    gap = np.where(near, gap, np.inf)
    return np.where(near.any(axis=1), np.argmin(gap, axis=1), NONE_AHEAD)


def follow_share(result: RaceResult, car: int, faster_mps: float) -> float:
    """The share of car ``car``'s race (its steps until it finished or retired) that it spent
    within FOLLOW_S behind a car whose mean speed over the race was under ``faster_mps`` (the
    speed it drives alone, say): how long a faster car stayed behind a slower one."""
    mine = result.ahead[:, car]
    racing = mine != NOT_RACING
    if not racing.any():
        return 0.0
    slower = result.cars["mean_speed_mps"].to_numpy() < faster_mps
    behind_slower = (mine >= 0) & slower[np.maximum(mine, 0)]
    return float(behind_slower[racing].mean())


class _RoadLog:
    """The order on the road, step by step, and each change of it: who gained or lost a place,
    on which race lap (the first line crossing after the start begins lap 1; the run to it counts
    as lap 1) and in which section; which car each car ran within FOLLOW_S behind; and the passes
    made in each section."""

    def __init__(self, track: Track, start_dist: np.ndarray, laps: int, car_length_m: float):
        self.track, self.laps, self.car_length_m = track, laps, car_length_m
        self.first_line = np.floor(start_dist.max() / track.length_m)
        self.place = standings(start_dist, np.full(start_dist.size, np.nan))
        self.rows: list[tuple] = []
        self.ahead: list[np.ndarray] = []
        self.passes_by_section: dict[str, int] = {sec.name: 0 for sec in track.sections}
        self.passes_before = np.zeros(start_dist.size, np.int64)

    def count_passes(self, passes: np.ndarray, section: np.ndarray) -> None:
        """This step's new passes (the race statistics' counts), by the section of the passer."""
        for k in np.flatnonzero(passes > self.passes_before):
            self.passes_by_section[self.track.sections[section[k]].name] += int(passes[k] - self.passes_before[k])
        self.passes_before = passes.copy()

    def follow(self, s: np.ndarray, speed: np.ndarray, racing: np.ndarray) -> None:
        """This step's car ahead of each car (NOT_RACING for a car that has finished or retired)."""
        near = car_ahead_within(self.track, s, speed, racing, self.car_length_m, FOLLOW_S)
        self.ahead.append(np.where(racing, near, NOT_RACING).astype(np.int16))

    def ahead_array(self, n: int) -> np.ndarray:
        return np.array(self.ahead, np.int16).reshape(-1, n)

    def update(self, t: int, dist: np.ndarray, finished_at: np.ndarray, section: np.ndarray) -> None:
        place = standings(dist, finished_at)
        for k in np.flatnonzero(place != self.place):
            lap = int(np.clip(np.floor(dist[k] / self.track.length_m) - self.first_line, 1, self.laps))
            self.rows.append((t + 1, int(k), lap, self.track.sections[section[k]].name, int(self.place[k]), int(place[k])))
        self.place = place

    def table(self, names: list[str]) -> pd.DataFrame:
        df = pd.DataFrame(self.rows, columns=["step", "car", "lap", "section", "from_place", "to_place"])
        df.insert(2, "entry", [names[k] for k in df["car"]])
        return df


class _Flag:
    """Who has taken the flag and who has retired. The finish is the start/finish line ``laps``
    laps after the first line crossing ahead of the leader, so every car's last lap is a timed
    lap; a car retires when it has gained under ``RETIRE_M`` in ``retire_after_s``. Either way
    it is parked, out of contacts and slipstream."""

    def __init__(self, race: Race, laps: int, retire_after_s: float):
        self.race = race
        world = race.world
        length = world.track.length_m
        self.finish_m = (np.floor(world.distance_m.max() / length) + 1 + laps) * length
        self.retire_steps = max(1, int(round(retire_after_s / STEP_DT)))
        self.finished_at = np.full(world.n, np.nan)
        self.retired = np.zeros(world.n, bool)
        self.ring = np.tile(world.distance_m, (self.retire_steps, 1))

    def racing(self) -> np.ndarray:
        return np.isnan(self.finished_at) & ~self.retired

    def update(self, t: int, dist: np.ndarray) -> None:
        """After step ``t``, with every car at ``dist``."""
        racing = self.racing()
        newly = racing & (dist >= self.finish_m)
        self.finished_at[newly] = (t + 1) * STEP_DT
        slot = t % self.retire_steps
        stuck = racing & ~newly & (t >= self.retire_steps) & (dist - self.ring[slot] < RETIRE_M)
        self.retired |= stuck
        self.ring[slot] = dist
        if (newly | stuck).any():
            self.race.retire(newly | stuck)


def _start(track: Track, car: CarParams, entries: list[Entry], ref, reward: RewardConfig | None,
           features: FeatureConfig | None, seed: int, launch: Launch | None, start_distance_m: float | None,
           rolling_start: float) -> Race:
    """The race on its grid (or at ``launch``), every non-policy entry given its driver."""
    n = len(entries)
    agents = np.array([[e.policy is not None for e in entries]])
    race = Race(track, car, 1, n, reward or RewardConfig(), ref, features=features, seed=seed)
    rng = np.random.default_rng([seed, 1])  # the race's own draws: launch jitter, AI skill
    pid = np.array([e.policy is None and e.pid_offset_m is not None for e in entries])
    ai = np.flatnonzero(~agents[0] & ~pid)
    if launch is None:
        start = -10.0 if start_distance_m is None else start_distance_m
        s, lateral = grid_positions(track, n, start_s=start, car_width_m=car.width_m)
        along, across = LAUNCH_JITTER_M
        s = np.mod(s + rng.uniform(-along, along, n), track.length_m)
        lateral = lateral + rng.uniform(-across, across, n)
        speed = rolling_start * track.interp(ref.speed, s)
    else:
        s, lateral, speed = (np.asarray(a, float) for a in (launch.s, launch.lateral, launch.speed))
    race.launch(np.arange(n), s, lateral, speed, 0.0, agent=agents[0])
    pace = np.array([e.pace or track.ai_pace for e in np.array(entries)[ai]])
    k = np.flatnonzero(pid)
    race.seat(np.arange(n), Lineup.of(
        ai=(ai, np.clip(pace + race.drivers.ai.skill_std * rng.standard_normal(ai.size), 0.1, 1.05)),
        pid=(k, [entries[i].pid_offset_m for i in k], [entries[i].pid_speed_mps for i in k])))
    return race


class _Drivers:
    """The policies' actions for their cars, one batched call per distinct policy; with
    ``switch``, the first policy's cars hand over once they have driven its distance."""

    def __init__(self, race: Race, entries: list[Entry], switch: tuple[Policy, float] | None):
        self.race, self.switch = race, switch
        self.by_policy: dict[int, tuple[Policy, np.ndarray]] = {}
        for k, e in enumerate(entries):
            if e.policy is not None:
                pol, cars = self.by_policy.get(id(e.policy), (e.policy, np.zeros(0, int)))
                self.by_policy[id(e.policy)] = (pol, np.append(cars, k))
        self.agent_index = {int(c): i for i, c in enumerate(race.agent_cars)}
        for pol in [p for p, _ in self.by_policy.values()] + ([switch[0]] if switch else []):
            bind(pol, race.world, race.ref)  # a hybrid's teacher over this race's cars
        self.start_dist = race.world.distance_m.copy()
        self.starter_cars = next(iter(self.by_policy.values()))[1] if (switch and self.by_policy) else np.zeros(0, int)

    def actions(self, obs: np.ndarray) -> np.ndarray:
        actions = np.zeros((self.race.n_agents, 2))
        for pol, cars in self.by_policy.values():
            rows = [self.agent_index[int(c)] for c in cars]
            actions[rows] = drive(pol, obs[rows], np.asarray(cars, np.int64))
        if self.switch is not None and self.starter_cars.size:
            dist = self.race.world.distance_m
            late = self.starter_cars[dist[self.starter_cars] - self.start_dist[self.starter_cars] >= self.switch[1]]
            if late.size:
                rows = [self.agent_index[int(c)] for c in late]
                actions[rows] = drive(self.switch[0], obs[rows], late)
        return actions


def _result_table(entries: list[Entry], world, stats: RaceStats, judges: Stewards, finished_at: np.ndarray,
                  retired: np.ndarray, start_dist: np.ndarray, elapsed_s: float) -> pd.DataFrame:
    final_dist = world.distance_m.copy()
    road = standings(final_dist, finished_at)
    place, total = adjusted_standings(final_dist, final_dist - start_dist, finished_at, judges.penalty_s, elapsed_s)
    counts = stats.per_car()
    rows = []
    for k, e in enumerate(entries):
        rows.append({
            "entry": e.name, "grid": k + 1, "place": int(place[k]), "road_place": int(road[k]),
            "finished": bool(np.isfinite(finished_at[k])), "retired": bool(retired[k]),
            "race_time_s": float(finished_at[k]), "penalties": int(judges.penalties[k]),
            "penalty_s": float(judges.penalty_s[k]), "warnings": int(judges.warnings[k]),
            "total_time_s": float(total[k]), "laps": int(world.laps_completed[k]),
            "best_lap_s": float(world.best_lap_time[k]), "off_course_s": float(counts["off_course_s"][k]),
            "wall_s": float(counts["wall_s"][k]), "collisions": int(counts["collisions"][k]),
            "at_fault_collisions": int(counts["at_fault_collisions"][k]), "passes": int(counts["passes"][k]),
            "clean_passes": int(counts["clean_passes"][k]),
            "distance_driven_m": float(final_dist[k] - start_dist[k]),  # what the car drove, retired or not
            # its mean speed over its race (to its flag, or to the end for a car that did not finish)
            "mean_speed_mps": float((final_dist[k] - start_dist[k]) / max(finished_at[k] if np.isfinite(finished_at[k])
                                                                          else elapsed_s, STEP_DT)),
            "gap_to_leader_m": float(final_dist.max() - final_dist[k]),  # where it ended, behind the car furthest on
        })
    return pd.DataFrame(rows)
