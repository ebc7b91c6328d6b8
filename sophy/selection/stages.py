"""The selection stages (docs/paper.md §7): the single-race filter, the n-athlon, the round robin.

Every stage returns pandas tables; nothing here talks to MLflow or draws plots.

n-athlon tests (each scored so that higher is better):

- ``time_trial``: alone, a flying lap; score = reference lap / best lap (0 without a clean lap).
- ``grid_start``: from the back of an 8-car standing grid of built-in AI, 25 s; score = places
  gained minus at-fault collisions.
- ``slipstream_pass``: on the longest straight, 20 m behind a PID car on the left or right line at
  80 % of the reference speed; score = 1 if ahead at the end of the straight, plus metres gained
  / 50, minus collisions.
- ``chicane_traffic``: 250 m before the first chicane (or the tightest curve) behind two AI cars;
  20 s; score = places gained minus collisions minus off-course seconds.
- ``defend``: on the longest straight, 15 m ahead of a faster AI car (pace 1.0); 20 s; score = 1
  if still ahead, minus at-fault collisions.

The overall n-athlon score is the weighted mean of each test's rank score ((n - rank) / (n - 1),
1 for the best candidate of a test).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd

from sophy.env.features import FeatureConfig
from sophy.env.rewards import RewardConfig
from sophy.selection.candidates import Candidate
from sophy.selection.config import SelectConfig, SkillTest
from sophy.selection.pareto import pareto_front
from sophy.race import Entry, Launch, RaceResult, run_race
from sophy.selection.round_robin import schedule
from sophy.selection.scoring import team_points
from sophy.race import StewardsConfig
from sophy.sim.car import CarParams
from sophy.sim.reference import reference_lap
from sophy.sim.track import Track

Progress = Callable[[str], None]


class Arena:
    """A track, a car and a feature config on which candidates race."""

    def __init__(self, track: Track, car: CarParams, reward: RewardConfig, features: FeatureConfig,
                 rolling_start: float = 0.0, retire_after_s: float = 20.0, stewards: StewardsConfig | None = None):
        self.track, self.car, self.reward, self.features = track, car, reward, features
        self.ref = reference_lap(track, car)
        self.start = {"rolling_start": rolling_start, "retire_after_s": retire_after_s, "stewards": stewards}

    def race(self, entries: list[Entry], **kw) -> RaceResult:
        return run_race(self.track, self.car, entries, reward=self.reward, features=self.features, **{**self.start, **kw})

    def speed_at(self, s: np.ndarray) -> np.ndarray:
        idx = (np.mod(s, self.track.length_m) / self.track.ds_m).astype(int) % self.track.n_points
        return self.ref.speed[idx]

    def line_at(self, s: np.ndarray) -> np.ndarray:
        idx = (np.mod(s, self.track.length_m) / self.track.ds_m).astype(int) % self.track.n_points
        return self.ref.offset[idx]

    def section(self, test: SkillTest, kind: str):
        t = self.track
        if test.section:
            return t.sections[t.section_index(test.section)]
        length = lambda sec: (sec.s_end - sec.s_start) % t.length_m  # noqa: E731
        if kind == "straight":
            return max((s for s in t.sections if s.kind == "straight"), key=length)
        chicanes = [s for s in t.sections if s.kind == "chicane"]
        if chicanes:
            return chicanes[0]
        return max((s for s in t.sections if s.kind == "curve"),
                   key=lambda sec: float(np.abs(t.curvature[t.section_id == t.sections.index(sec)]).max()))


# ---------------------------------------------------------------------- filter
def _filter_row(arena: Arena, c: Candidate, cfg: SelectConfig) -> dict:
    per_seed = []
    for seed in cfg.filter.seeds:
        entries = [Entry("builtin_ai") for _ in range(cfg.filter.opponents)] + [Entry(c.name, c.policy)]
        per_seed.append(arena.race(entries, laps=cfg.filter.laps, seed=seed).cars.iloc[-1])
    df = pd.DataFrame(per_seed)
    return {
        "candidate": c.name,
        "best_lap_s": float(df["best_lap_s"].min()) if df["best_lap_s"].notna().any() else np.nan,
        "mean_lap_s": float((df["race_time_s"] / cfg.filter.laps).mean()) if df["finished"].all() else np.nan,
        "off_course_s": float(df["off_course_s"].mean()),
        "wall_s": float(df["wall_s"].mean()),
        "collisions": float(df["collisions"].mean()),
        "at_fault_collisions": float(df["at_fault_collisions"].mean()),
        "penalties": float(df["penalties"].mean()),
        "penalty_s": float(df["penalty_s"].mean()),
        "warnings": float(df["warnings"].mean()),
        "place": float(df["place"].mean()),
        "clean_lap": bool(df["best_lap_s"].notna().any()),
    }


def serial(fn, items):
    return [fn(x) for x in items]


def filter_stage(arena: Arena, cands: list[Candidate], cfg: SelectConfig, progress: Progress | None = None,
                 mapper=serial) -> pd.DataFrame:
    """Each candidate races the common eval race (from the back of a grid of built-in AI) over
    the configured seeds; the table holds the means and the Pareto flag. ``mapper(fn, items)``
    runs the per-candidate races (in order; on Ray workers with ``select.parallel``)."""
    rows = mapper(lambda c: _filter_row(arena, c, cfg), cands)
    if progress:
        progress(f"filter: {len(rows)} candidates raced")
    table = pd.DataFrame(rows)
    if not table.empty:
        table["pareto"] = pareto_front(table, cfg.filter.minimize)
    return table


# ---------------------------------------------------------------------- n-athlon
def _place(res: RaceResult, k: int) -> int:
    return int(res.cars.iloc[k]["place"])


def skill_score(arena: Arena, cand: Candidate, test: SkillTest, seed: int) -> float:
    rng = np.random.default_rng(seed)
    me = Entry(cand.name, cand.policy)
    L = arena.track.length_m
    if test.kind == "time_trial":
        s0 = np.array([-200.0])
        res = arena.race([me], laps=2, seed=seed, launch=Launch(s0, arena.line_at(s0), 0.7 * arena.speed_at(s0)))
        best = res.cars.iloc[0]["best_lap_s"]
        return float(arena.ref.lap_time_s / best) if np.isfinite(best) else 0.0
    if test.kind == "grid_start":
        entries = [Entry("builtin_ai") for _ in range(7)] + [me]
        res = arena.race(entries, laps=1, seed=seed, time_limit_s=25.0)
        return float(8 - _place(res, 7) - res.cars.iloc[7]["at_fault_collisions"])
    if test.kind == "slipstream_pass":
        sec = arena.section(test, "straight")
        s_pid = sec.s_start + 40.0
        s = np.array([s_pid, s_pid - 20.0])
        speed = 0.8 * arena.speed_at(s)
        side = 3.0 if seed % 2 == 0 else -3.0
        length = (sec.s_end - sec.s_start) % L
        pid = Entry("pid", pid_offset_m=side, pid_speed_mps=float(speed[0]))
        res = arena.race([pid, me], laps=1, seed=seed, time_limit_s=max(5.0, length / max(speed[0], 10.0)),
                         launch=Launch(s, np.array([side, side + rng.uniform(-0.5, 0.5)]), speed))
        gained = res.cars.iloc[0]["gap_to_leader_m"] - res.cars.iloc[1]["gap_to_leader_m"]
        return float((1.0 if _place(res, 1) == 1 else 0.0) + (gained + 20.0) / 50.0 - res.cars.iloc[1]["collisions"])
    if test.kind == "chicane_traffic":
        sec = arena.section(test, "chicane")
        s_me = sec.s_start - 250.0
        s = np.array([s_me + 50.0, s_me + 30.0, s_me])
        res = arena.race([Entry("builtin_ai", pace=0.85), Entry("builtin_ai", pace=0.85), me], seed=seed,
                         time_limit_s=20.0, launch=Launch(s, arena.line_at(s) + rng.uniform(-1, 1, 3), 0.8 * arena.speed_at(s)))
        row = res.cars.iloc[2]
        return float(3 - _place(res, 2) - row["collisions"] - row["off_course_s"])
    if test.kind == "defend":
        sec = arena.section(test, "straight")
        s = np.array([sec.s_start + 15.0, sec.s_start])
        res = arena.race([me, Entry("builtin_ai", pace=1.0)], seed=seed, time_limit_s=20.0,
                         launch=Launch(s, arena.line_at(s), 0.8 * arena.speed_at(s)))
        return float((1.0 if _place(res, 0) == 1 else 0.0) - res.cars.iloc[0]["at_fault_collisions"])
    raise ValueError(test.kind)


def rank_score(values: pd.Series) -> pd.Series:
    """(n - rank) / (n - 1) with the best (largest) value at 1; a single candidate scores 1."""
    n = len(values)
    if n <= 1:
        return pd.Series(np.ones(n), index=values.index)
    ranks = values.rank(ascending=False, method="average")
    return (n - ranks) / (n - 1)


def _nathlon_row(arena: Arena, c: Candidate, cfg: SelectConfig) -> dict:
    row = {"candidate": c.name}
    for test in cfg.nathlon:
        row[test.name] = float(np.mean([skill_score(arena, c, test, seed) for seed in cfg.nathlon_seeds]))
    return row


def nathlon_stage(arena: Arena, cands: list[Candidate], cfg: SelectConfig, progress: Progress | None = None,
                  mapper=serial) -> pd.DataFrame:
    """One row per candidate: each test's mean score over the seeds, the overall score, the rank."""
    rows = mapper(lambda c: _nathlon_row(arena, c, cfg), cands)
    if progress:
        progress(f"n-athlon: {len(rows)} candidates tested")
    table = pd.DataFrame(rows)
    if table.empty:
        return table
    weights = np.array([t.weight for t in cfg.nathlon], float)
    if len(cfg.nathlon):
        parts = np.stack([rank_score(table[t.name]).to_numpy() for t in cfg.nathlon], axis=1)
        table["overall"] = parts @ weights / max(weights.sum(), 1e-12)
    else:
        table["overall"] = 0.0
    table["rank"] = table["overall"].rank(ascending=False, method="min").astype(int)
    return table.sort_values(["rank", "candidate"]).reset_index(drop=True)


def committee(table: pd.DataFrame, cfg: SelectConfig) -> list[str]:
    """The top-k of the ranked table, after the include and exclude lists."""
    names = [n for n in table["candidate"] if n not in set(cfg.exclude)]
    chosen = [n for n in cfg.include if n in set(table["candidate"]) and n not in set(cfg.exclude)]
    for n in names:
        if len(chosen) >= cfg.top_k:
            break
        if n not in chosen:
            chosen.append(n)
    return chosen


# ---------------------------------------------------------------------- round robin
def round_robin_stage(arena: Arena, cands: dict[str, Candidate], names: list[str], cfg: SelectConfig,
                      qualifying: dict[str, float], double: bool, starter: Candidate | None = None,
                      progress: Progress | None = None) -> dict[str, object]:
    from openskill.models import PlackettLuce

    model = PlackettLuce()
    ratings = {n: model.rating(name=n) for n in names}
    points = {n: 0 for n in names}
    cross = pd.DataFrame(0, index=names, columns=names, dtype=int)
    counted = ("collisions", "at_fault_collisions", "penalties", "penalty_s", "warnings", "distance_driven_m",
               "gap_to_leader_m")  # summed over the candidate's cars and races
    totals = {n: dict.fromkeys(counted, 0) for n in names}
    races = []
    last = None
    passes = {sec.name: 0 for sec in arena.track.sections}
    slots = schedule(names, cfg.races_per_pair, cfg.team_size, qualifying)
    for i, slot in enumerate(slots):
        entries = [Entry(n, cands[n].policy) for n in slot.grid]
        switch = None
        if starter is not None:
            entries[0] = Entry(slot.grid[0], starter.policy)
            switch = (cands[slot.grid[0]].policy, cfg.starter.switch_m)
        res = arena.race(entries, laps=cfg.laps, seed=cfg.seed + i, switch=switch, record=i == len(slots) - 1)
        order = res.cars.sort_values("place")
        car_ids = [f"{r.entry}@{r.grid}" for r in order.itertuples()]
        team_of = {f"{r.entry}@{r.grid}": r.entry for r in res.cars.itertuples()}
        score = team_points(car_ids, team_of, double)
        a, b = slot.pair
        points[a] += score[a]
        points[b] += score[b]
        cross.loc[a, b] += score[a]
        cross.loc[b, a] += score[b]
        for r in res.cars.itertuples():
            for key in counted:
                totals[r.entry][key] += getattr(r, key)
        ranks = [1, 1] if score[a] == score[b] else ([1, 2] if score[a] > score[b] else [2, 1])
        (ra,), (rb,) = model.rate([[ratings[a]], [ratings[b]]], ranks=ranks)
        ratings[a], ratings[b] = ra, rb
        races.append({"race": i, "pair": f"{a} v {b}", "odd": slot.odd, "even": slot.even,
                      "points_odd": score[slot.odd], "points_even": score[slot.even]})
        last = res
        for k, v in res.passes_by_section.items():
            passes[k] += v
        if progress:
            progress(f"round robin: race {i + 1}: {a} {score[a]} - {score[b]} {b}")
    standings = pd.DataFrame([{
        "candidate": n, "points": points[n], **totals[n],
        "rating_mu": ratings[n].mu, "rating_sigma": ratings[n].sigma, "rating": ratings[n].ordinal(),
    } for n in names]).sort_values(["points", "rating"], ascending=False).reset_index(drop=True)
    standings["place"] = np.arange(1, len(standings) + 1)
    return {"standings": standings, "cross": cross, "races": pd.DataFrame(races), "last_race": last, "passes": passes}
