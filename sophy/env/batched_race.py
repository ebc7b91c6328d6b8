"""The batched multi-car race interface used by the rollouts.

``worlds x cars`` cars on one track. In each world the policy drives the cars chosen by
``agent_mask[worlds, cars]``; every other active car is driven by the opponent driver (the
built-in AI by default, or any object with ``actions() -> [worlds, cars, 2]``). Observations,
rewards and flags are returned for the agent cars only, as ``[n_agents, ...]`` arrays in the
order of :attr:`BatchedRace.agent_cars` (flat ``world * cars + car`` indices). The race owns its
set-up: :meth:`launch` places cars (racing or parked, agents or not, in ghost worlds or not) with
their delays and statistics, :meth:`retire` parks them. Each world keeps its own clock and
truncates at ``time_limit_s`` (None: never; a caller with tasks of its own ends them itself).

One step::

    before = snapshot; world.step(all actions, with delays); race statistics;
    features(agent cars); reward components(before -> now, agent cars); flags and lap times.

The race keeps the statistics of every car (:class:`~sophy.env.race_stats.RaceStats`, as
``stats``): collisions, fouls and their price, passes. The reward's ``foul`` component reads the
price from them, and rollout evals, selection races and the stewards count with them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from sophy.env.delay import ActionDelay, DelayConfig
from sophy.env.features import FeatureComputer, FeatureConfig
from sophy.env.race_stats import RaceStats
from sophy.env.rewards import RaceSnapshot, RewardComputer, RewardConfig
from sophy.sim.car import CarParams
from sophy.sim.track import Track
from sophy.sim.world import STEP_DT, World


class IdleDriver:
    """An opponent driver that drives nothing: zero actions ``[worlds, cars, 2]`` (for worlds
    whose non-agent cars are driven elsewhere, or parked)."""

    def __init__(self, n_worlds: int, n_cars: int):
        self.zeros = np.zeros((n_worlds, n_cars, 2))

    def actions(self) -> np.ndarray:
        return self.zeros


@dataclass
class RaceStep:
    obs: np.ndarray  # [n_agents, obs_dim] float32
    reward: np.ndarray  # [n_agents]
    terminated: np.ndarray  # [n_agents] bool (never set: the race is a continuing task)
    truncated: np.ndarray  # [n_agents] bool, the world's time limit
    components: dict[str, np.ndarray]  # each reward component, [n_agents]
    info: dict[str, np.ndarray] = field(default_factory=dict)


class BatchedRace:
    def __init__(
        self,
        track: Track,
        car: CarParams,
        n_worlds: int,
        n_cars: int,
        agent_mask: np.ndarray,
        reward: RewardConfig,
        features: FeatureConfig | None = None,
        delay: DelayConfig | None = None,
        opponents=None,
        time_limit_s: float | None = 150.0,
        seed: int = 0,
    ):
        self.world = World(track, car, n_worlds, n_cars)
        self.features = FeatureComputer(self.world, features)
        self.rewards = RewardComputer(self.world, reward)
        self.stats = RaceStats(self.world)
        self.delay = ActionDelay(self.world.n, delay or DelayConfig(), seed=seed + 1)
        self.time_limit_s = None if time_limit_s is None else float(time_limit_s)
        self.world_time = np.zeros(n_worlds)
        self.set_agents(agent_mask)
        if opponents is None:
            from sophy.sim.ai import BuiltinAI

            opponents = BuiltinAI(self.world, seed=seed + 2)
        self.opponents = opponents
        self.timers = {"env_sim": 0.0, "env_stats": 0.0, "env_features": 0.0, "env_rewards": 0.0}

    # ------------------------------------------------------------------ set-up
    @property
    def obs_dim(self) -> int:
        return self.features.size

    @property
    def n_agents(self) -> int:
        return len(self.agent_cars)

    def set_agents(self, agent_mask: np.ndarray) -> None:
        mask = np.asarray(agent_mask, bool).reshape(self.world.n_worlds, self.world.n_cars)
        self.agent_mask = mask
        self.agent_cars = np.flatnonzero(mask.reshape(-1))
        self.agent_world = self.agent_cars // self.world.n_cars

    def launch(self, cars: np.ndarray, s, lateral=0.0, speed=0.0, heading=0.0, active: np.ndarray | None = None,
               agent: np.ndarray | None = None, ghost: bool | None = None) -> np.ndarray:
        """Launch ``cars`` (flat indices) at their specs (per car, or scalars; those of
        :meth:`~sophy.sim.world.World.reset`): the ``active`` ones (all by default) race, the others
        are parked. ``agent`` (per car) makes them the policy's or not; ``ghost`` sets their worlds'
        ghost flag. Their delays and statistics restart, and so do their worlds' clocks. Returns
        the observations of the launched cars that are agents."""
        w = self.world
        cars = np.asarray(cars, np.int64).reshape(-1)
        active = np.ones(cars.size, bool) if active is None else np.asarray(active, bool)
        if ghost is not None:
            w.ghost[np.unique(cars // w.n_cars)] = ghost
        per_car = lambda v: _scatter(w.n, cars, np.broadcast_to(np.asarray(v, np.float64), cars.shape))  # noqa: E731
        w.reset(_mask(w.n, cars[active]).reshape(w.n_worlds, w.n_cars),
                *(per_car(v).reshape(w.n_worlds, w.n_cars) for v in (s, lateral, speed, heading)))
        if not active.all():
            w.deactivate(_mask(w.n, cars[~active]))
        self.delay.reset(_mask(w.n, cars))
        self.stats.reset(_mask(w.n, cars))
        self.world_time[np.unique(cars // w.n_cars)] = 0.0
        if agent is not None:
            mask = self.agent_mask.reshape(-1).copy()
            mask[cars] = agent
            self.set_agents(mask)
        return self.features(cars[self.agent_mask.reshape(-1)[cars]])

    def retire(self, cars: np.ndarray) -> None:
        """Park ``cars`` (a flat mask or indices): out of the race, its contacts and slipstream."""
        self.world.deactivate(_mask(self.world.n, cars))

    def speed(self) -> np.ndarray:
        """Every car's speed (m/s, flat)."""
        return self.world.speed()

    def reset(self, mask: np.ndarray, s, lateral=0.0, speed=0.0, heading_offset=0.0) -> np.ndarray:
        """Launch the cars of ``mask[worlds, cars]``; a world with any launched car restarts its clock.

        Returns the observations of all agent cars.
        """
        w = self.world
        cars = np.flatnonzero(np.asarray(mask, bool).reshape(-1))
        pick = lambda v: np.broadcast_to(np.asarray(v, np.float64), (w.n_worlds, w.n_cars)).reshape(-1)[cars]  # noqa: E731
        self.launch(cars, *(pick(v) for v in (s, lateral, speed, heading_offset)))
        return self.features(self.agent_cars)

    def observe(self) -> np.ndarray:
        return self.features(self.agent_cars)

    # ------------------------------------------------------------------ step
    def step(self, agent_actions: np.ndarray) -> RaceStep:
        w = self.world
        t0 = time.perf_counter()
        actions = np.asarray(self.opponents.actions(), np.float64).reshape(w.n, 2).copy()
        actions[self.agent_cars] = np.asarray(agent_actions, np.float64).reshape(-1, 2)
        before = RaceSnapshot.take(w)
        delayed = np.zeros(w.n, bool)
        if self.delay.active:
            held, current, hold, delayed = self.delay.push(actions)
            # Delays apply to the agent cars only; opponents drive on time.
            agents = np.zeros(w.n, bool)
            agents[self.agent_cars] = True
            current = np.where(agents[:, None], current, actions)
            hold = np.where(agents, hold, 0)
            delayed &= agents
            w.step(current, held_actions=held, hold_frames=hold)
        else:
            w.step(actions)
        self.world_time += STEP_DT
        ts = time.perf_counter()
        self.stats.update()
        t1 = time.perf_counter()
        obs = self.features(self.agent_cars)
        t2 = time.perf_counter()
        cars = self.agent_cars
        components = self.rewards.components(before, cars, self.stats)
        reward = self.rewards.total(components)
        t3 = time.perf_counter()
        self.timers["env_sim"] += ts - t0
        self.timers["env_stats"] += t1 - ts
        self.timers["env_features"] += t2 - t1
        self.timers["env_rewards"] += t3 - t2
        truncated = np.zeros(len(cars), bool) if self.time_limit_s is None else (
            self.world_time[self.agent_world] >= self.time_limit_s - 1e-9)
        contact_any = w.contact.reshape(w.n, w.n_cars).any(axis=1)
        info = {
            "off_course": w.off_course[cars],
            "wall_contact": w.wall_contact[cars],
            "car_contact": contact_any[cars],
            "lap_completed": w.lap_completed[cars],
            "lap_valid": w.lap_valid[cars],
            "last_lap_time": w.last_lap_time[cars],
            "best_lap_time": w.best_lap_time[cars],
            "laps_completed": w.laps_completed[cars],
            "off_course_time": w.off_course_time[cars],
            "wall_time": w.wall_time[cars],
            "distance_m": w.distance_m[cars],
            "delayed": delayed[cars],
        }
        return RaceStep(obs, reward, np.zeros(len(cars), bool), truncated, components, info)


def _mask(n: int, cars: np.ndarray) -> np.ndarray:
    """A flat mask of ``n`` cars from a mask or from indices."""
    cars = np.asarray(cars)
    return cars.reshape(-1).copy() if cars.dtype == bool else np.isin(np.arange(n), cars)


def _scatter(n: int, cars: np.ndarray, values: np.ndarray) -> np.ndarray:
    out = np.zeros(n)
    out[cars] = values
    return out


__all__ = ["BatchedRace", "IdleDriver", "RaceStep"]


def warm_up() -> float:
    """Compile (or load from numba's on-disk cache) the simulator's and the env's kernels, and
    the race statistics', with one step of a two-car race on a small ring; the seconds it took.
    ``make install`` runs it, so the compile is paid once, at install."""

    from sophy.env.rewards import load_reward
    from sophy.sim.car import get_car

    t0 = time.perf_counter()
    angle = np.linspace(0.0, 2 * np.pi, 64, endpoint=False)
    ring = Track("warm-up ring", 100 * np.cos(angle), 100 * np.sin(angle), np.full(64, 6.0), np.full(64, 6.0))
    race = BatchedRace(ring, get_car("gt3"), 1, 2, np.ones((1, 2), bool), load_reward("maggiore"), seed=0)
    race.reset(np.ones((1, 2), bool), np.array([[0.0, 8.0]]), speed=10.0)
    race.step(np.zeros((2, 2)))
    return time.perf_counter() - t0
