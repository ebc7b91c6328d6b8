"""Races between checkpoints and the built-in AI: the unit of the filter, n-athlon and round robin.

One race is one world: the entries take the grid in order (two columns, 8 m between rows,
standing start) and race ``laps`` laps. Every policy drives its own cars with one batched
exploit pass per step; AI entries use the built-in AI at its track pace. The race ends when every
car has finished (or ``time_limit_s`` runs out); cars are ranked by laps done, then distance.
The result has per-car metrics, the gap to the leader over the race, and passes per section.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from sophy.agent.policy import Policy
from sophy.env.batched import BatchedRace
from sophy.env.features import FeatureConfig
from sophy.env.rewards import RewardConfig
from sophy.scenarios.opponents import MixedDriver
from sophy.sim.car import CarParams
from sophy.sim.limit import reference_lap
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
    gap_s: np.ndarray  # [steps, cars] time behind the leader (s)
    passes_by_section: dict[str, int]
    trace: dict[str, np.ndarray] = field(default_factory=dict)  # x, y, yaw per step for replays


class _Idle:
    def __init__(self, n):
        self.zeros = np.zeros((1, n, 2))

    def actions(self):
        return self.zeros


def grid_positions(track: Track, n: int, spacing_m: float = 8.0, start_s: float = -10.0) -> tuple[np.ndarray, np.ndarray]:
    rows = np.arange(n) // 2
    s = np.mod(start_s - rows * spacing_m, track.length_m)
    lateral = np.where(np.arange(n) % 2 == 0, 2.5, -2.5)
    return s, lateral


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
) -> RaceResult:
    """``switch=(policy, distance_m)``: every car of the *first* policy entry hands over to
    ``policy`` once it has driven ``distance_m`` (the starter-policy option)."""
    n = len(entries)
    if not 1 <= n <= 20:
        raise ValueError("a race takes 1 to 20 cars")
    ref = reference_lap(track, car)
    agents = np.array([[e.policy is not None for e in entries]])
    race = BatchedRace(track, car, 1, n, agents, reward or RewardConfig(), features=features,
                       opponents=_Idle(n), time_limit_s=1e9, seed=seed)
    driver = MixedDriver(race.world, ref, race.features, seed=seed)
    race.opponents = driver
    pid = np.array([e.policy is None and e.pid_offset_m is not None for e in entries])
    ai = np.flatnonzero(~agents[0] & ~pid)
    if launch is None:
        start = -10.0 if start_distance_m is None else start_distance_m
        s, lateral = grid_positions(track, n, start_s=start)
        speed = np.zeros(n)
    else:
        s, lateral, speed = (np.asarray(a, float) for a in (launch.s, launch.lateral, launch.speed))
    race.reset(np.ones((1, n), bool), s[None], lateral[None], speed[None], 0.0)
    if ai.size:
        driver.assign_ai(ai, np.array([e.pace or track.ai_pace for e in np.array(entries)[ai]]))
    if pid.any():
        k = np.flatnonzero(pid)
        driver.assign_pid(k, np.array([entries[i].pid_offset_m for i in k]), np.array([entries[i].pid_speed_mps for i in k]))
    world = race.world
    # The finish is the start/finish line `laps` laps after the first line crossing ahead of the
    # leader, so every car's last lap is a timed lap.
    finish_m = (np.floor(world.distance_m.max() / track.length_m) + 1 + laps) * track.length_m
    limit = time_limit_s or (laps * ref.standing_lap_time_s * 1.6 + 30.0)
    steps = int(limit / STEP_DT)
    by_policy: dict[int, tuple[Policy, np.ndarray]] = {}
    for k, e in enumerate(entries):
        if e.policy is not None:
            key = id(e.policy)
            pol, cars = by_policy.get(key, (e.policy, np.zeros(0, int)))
            by_policy[key] = (pol, np.append(cars, k))
    agent_index = {int(c): i for i, c in enumerate(race.agent_cars)}
    obs = race.observe()
    finished_at = np.full(n, np.nan)
    # A collision is a contact after at least 1 s without one (rubbing that flickers from step to
    # step counts once); the same for at-fault collisions.
    contacts = np.zeros(n)
    at_fault = np.zeros(n)
    last_contact = np.full(n, -1e9)
    last_fault = np.full(n, -1e9)
    quiet = int(round(1.0 / STEP_DT))
    gaps, trace = [], {"x": [], "y": [], "yaw": []}
    section_of_pass: dict[str, int] = {sec.name: 0 for sec in track.sections}
    order_prev = np.argsort(-world.distance_m)
    start_dist = world.distance_m.copy()
    starter_cars = next(iter(by_policy.values()))[1] if (switch and by_policy) else np.zeros(0, int)
    for t in range(steps):
        actions = np.zeros((race.n_agents, 2))
        for pol, cars in by_policy.values():
            rows = [agent_index[int(c)] for c in cars]
            actions[rows] = pol.act(obs[rows], explore=False)
        if switch is not None and starter_cars.size:
            late = starter_cars[world.distance_m[starter_cars] - start_dist[starter_cars] >= switch[1]]
            if late.size:
                rows = [agent_index[int(c)] for c in late]
                actions[rows] = switch[0].act(obs[rows], explore=False)
        out = race.step(actions)
        obs = out.obs
        contact_any = world.contact[0].any(axis=1)
        contacts += contact_any & (t - last_contact > quiet)
        last_contact[contact_any] = t
        fault = np.zeros(n, bool)
        fault[race.agent_cars] = (out.components["rear_end"] < 0) | (out.components["unsporting"] < 0)
        at_fault += fault & (t - last_fault > quiet)
        last_fault[fault] = t
        dist = world.distance_m.copy()
        newly = np.isnan(finished_at) & (dist >= finish_m)
        finished_at[newly] = (t + 1) * STEP_DT
        order = np.argsort(-dist)
        rank_prev = np.empty(n, int)
        rank_prev[order_prev] = np.arange(n)
        rank = np.empty(n, int)
        rank[order] = np.arange(n)
        gained = np.flatnonzero(rank < rank_prev)
        for k in gained:
            section_of_pass[track.sections[world.section[k]].name] += int(rank_prev[k] - rank[k])
        order_prev = order
        lead = dist.max()
        speed = max(float(world.speed()[order[0]]), 5.0)
        gaps.append((lead - dist) / speed)
        if record:
            trace["x"].append(world.state.x.copy())
            trace["y"].append(world.state.y.copy())
            trace["yaw"].append(world.state.yaw.copy())
        if np.all(~np.isnan(finished_at)):
            break
    final_dist = world.distance_m.copy()
    rank_key = np.where(np.isnan(finished_at), 1e9 - final_dist, finished_at)
    place = np.empty(n, int)
    place[np.argsort(rank_key, kind="stable")] = np.arange(1, n + 1)
    rows = []
    for k, e in enumerate(entries):
        rows.append({
            "entry": e.name, "grid": k + 1, "place": int(place[k]), "finished": bool(np.isfinite(finished_at[k])),
            "race_time_s": float(finished_at[k]), "laps": int(world.laps_completed[k]),
            "best_lap_s": float(world.best_lap_time[k]), "off_course_s": float(world.off_course_time[k]),
            "wall_s": float(world.wall_time[k]), "collisions": int(contacts[k]),
            "at_fault_collisions": int(at_fault[k]), "distance_m": float(final_dist[k] - final_dist.min()),
        })
    return RaceResult(pd.DataFrame(rows), np.array(gaps), section_of_pass,
                      {k: np.array(v) for k, v in trace.items()} if record else {})
