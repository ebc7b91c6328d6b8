"""Launch sampling: where each car of a world starts, for a scenario, the warm-up or an eval.

A plan covers one world of ``n_cars`` slots: which slots are agent cars, which are opponents
(and of which group), and each active car's arc length, lateral offset, speed and heading.
Unused slots stay inactive. Every call draws new randomness from ``rng``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sophy.scenarios.spec import ScenarioSpec
from sophy.sim.reference import ReferenceLap
from sophy.sim.track import Track

MPH = 0.44704


@dataclass
class WorldLaunch:
    active: np.ndarray  # [C] bool
    agent: np.ndarray  # [C] bool
    s: np.ndarray  # [C] m
    lateral: np.ndarray  # [C] m, + left
    speed: np.ndarray  # [C] m/s
    heading: np.ndarray  # [C] rad, relative to the centre line

    @classmethod
    def empty(cls, n_cars: int) -> "WorldLaunch":
        z = np.zeros(n_cars)
        return cls(np.zeros(n_cars, bool), np.zeros(n_cars, bool), z.copy(), z.copy(), z.copy(), z.copy())


def _index(track: Track, s: np.ndarray) -> np.ndarray:
    return (np.mod(s, track.length_m) / track.ds_m).astype(np.int64) % track.n_points


def _lateral(track: Track, ref: ReferenceLap, s: np.ndarray, jitter: np.ndarray) -> np.ndarray:
    idx = _index(track, s)
    lo = -track.width_right[idx] + 1.5
    hi = track.width_left[idx] - 1.5
    return np.clip(ref.offset[idx] + jitter, lo, hi)


def _spread_over_lap(track: Track, n_cars: int, rng: np.random.Generator) -> np.ndarray:
    """Arc lengths of ``n_cars`` evenly over the lap from a random origin, jittered by +-5 m."""
    L = track.length_m
    return np.mod(rng.uniform(0, L) + np.arange(n_cars) * (L / n_cars) + rng.uniform(-5, 5, n_cars), L)


def staggered_grid(track: Track, n: int, spacing_m: float = 8.0, start_s: float = -10.0,
                   car_width_m: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """A staggered grid, two by two: rows ``spacing_m`` apart, the second column half a row
    back, the columns either side of the centre line with room to the track edge."""
    k = np.arange(n)
    s = np.mod(start_s - k * spacing_m / 2, track.length_m)
    half = np.minimum(track.interp(track.width_left, s), track.interp(track.width_right, s))
    offset = np.minimum(2.5, np.maximum(half - car_width_m / 2 - 0.5, car_width_m / 2 + 0.3))
    return s, np.where(k % 2 == 0, offset, -offset)


def plan_scenario(spec: ScenarioSpec, track: Track, ref: ReferenceLap, n_cars: int, rng: np.random.Generator) -> WorldLaunch:
    """Groups of ``spec.agents`` agents and ``spec.opponents`` opponents, spread over the lap or at
    a section; the agents take random places in their group, its back places (``formation:
    behind``), or one side of the centre line beside their opponent (``abreast``)."""
    plan = WorldLaunch.empty(n_cars)
    g = spec.group_size
    groups = 1 if spec.section is not None else spec.groups_in(n_cars)
    L = track.length_m
    if spec.section is not None:
        sec = track.sections[track.section_index(spec.section)]
        anchors = np.array([sec.s_start - spec.launch_before_m])
    else:
        anchors = rng.uniform(0, L) + np.arange(groups) * (L / groups)
    slot = 0
    for anchor in anchors:
        cars = np.arange(slot, slot + g)
        slot += g
        agent_pos = rng.choice(g, size=spec.agents, replace=False)  # places in the group, front to back
        if spec.formation == "behind":
            agent_pos = np.arange(g - spec.agents, g)
        if spec.formation == "abreast":
            s = np.full(2, anchor)
            side = rng.choice([-1.0, 1.0])
            lateral = side * np.array([1.0, -1.0]) * rng.uniform(1.3, 1.8)  # about the centre line: room both sides
            speed = np.full(2, rng.uniform(spec.speed_frac[0], spec.speed_frac[1]) * ref.speed[_index(track, s)][0])
        elif spec.grid:
            s, lateral = staggered_grid(track, g, spec.grid_spacing_m, anchor)
            lateral = lateral + rng.normal(0, 0.1, g)
            speed = np.zeros(g)
        else:
            gaps = rng.uniform(spec.spacing_m[0], spec.spacing_m[1], g - 1)
            s = anchor - np.concatenate([[0.0], np.cumsum(gaps)])
            lateral = _lateral(track, ref, s, rng.uniform(-spec.lateral_m, spec.lateral_m, g))
            base = rng.uniform(spec.speed_frac[0], spec.speed_frac[1])
            speed = np.clip(base + rng.normal(0, 0.02, g), 0.0, 1.2) * ref.speed[_index(track, s)]
        plan.active[cars] = True
        plan.agent[cars[agent_pos]] = True
        plan.s[cars] = np.mod(s, L)
        plan.lateral[cars] = lateral
        plan.speed[cars] = speed
        plan.heading[cars] = rng.normal(0.0, 0.02, g)
    return plan


def plan_warmup(track: Track, n_cars: int, rng: np.random.Generator, speed_mph: tuple[float, float]) -> WorldLaunch:
    """Every slot an agent car driving random actions, spread over the lap at 0-60 mph with jitter."""
    plan = WorldLaunch.empty(n_cars)
    s = _spread_over_lap(track, n_cars, rng)
    idx = _index(track, s)
    plan.active[:] = True
    plan.agent[:] = True
    plan.s[:] = s
    plan.lateral[:] = rng.uniform(-1, 1, n_cars) * np.minimum(track.width_left[idx], track.width_right[idx]) * 0.6
    plan.speed[:] = rng.uniform(speed_mph[0], speed_mph[1], n_cars) * MPH
    plan.heading[:] = rng.normal(0.0, 0.05, n_cars)
    return plan


def plan_demo(track: Track, ref: ReferenceLap, n_cars: int, rng: np.random.Generator) -> WorldLaunch:
    """Demonstration launch: every slot a car of a 1v0 world, spread over the lap near the racing
    line at 30-90 % of the reference speed (the built-in AI drives them; their data is agent data)."""
    plan = WorldLaunch.empty(n_cars)
    s = _spread_over_lap(track, n_cars, rng)
    plan.active[:] = plan.agent[:] = True
    plan.s[:] = s
    plan.lateral[:] = _lateral(track, ref, s, rng.uniform(-1.5, 1.5, n_cars))
    plan.speed[:] = rng.uniform(0.3, 0.9, n_cars) * ref.speed[_index(track, s)]
    plan.heading[:] = rng.normal(0.0, 0.02, n_cars)
    return plan


def plan_eval(track: Track, ref: ReferenceLap, n_cars: int, n_agents: int, opponents: int, rng: np.random.Generator) -> WorldLaunch:
    """Eval launch: ``n_agents`` cars spread over the lap, each 150 m before a point it will pass at
    speed, with ``opponents`` AI cars ahead of each (0 for a time trial)."""
    plan = WorldLaunch.empty(n_cars)
    g = 1 + opponents
    n_groups = max(1, min(n_agents, n_cars // g))
    L = track.length_m
    anchors = rng.uniform(0, L) + np.arange(n_groups) * (L / n_groups)
    for k, anchor in enumerate(anchors):
        cars = np.arange(k * g, k * g + g)
        s = anchor + np.arange(g) * 25.0  # the agent last: it has to pass
        lateral = _lateral(track, ref, s, rng.uniform(-0.5, 0.5, g))
        plan.active[cars] = True
        plan.agent[cars[0]] = True
        plan.s[cars] = np.mod(s, L)
        plan.lateral[cars] = lateral
        plan.speed[cars] = 0.7 * ref.speed[_index(track, s)]
    return plan


def plan_from_points(points: list[dict], n_cars: int) -> WorldLaunch:
    """Agent cars launched from recorded states (mistake learning), one per slot."""
    plan = WorldLaunch.empty(n_cars)
    for k, p in enumerate(points[:n_cars]):
        plan.active[k] = plan.agent[k] = True
        plan.s[k], plan.lateral[k], plan.speed[k], plan.heading[k] = p["s"], p["lateral"], p["speed"], p["heading"]
    return plan
