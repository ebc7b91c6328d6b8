"""A race with its drivers: the one owner of a race's set-up for the rollouts and the selection.

:class:`Race` is the env's :class:`~sophy.env.batched_race.BatchedRace` (world, features,
rewards, statistics, delays, launches) with no time limit of its own, whose non-agent cars are
driven by a :class:`~sophy.scenarios.opponents.MixedDriver`. A caller launches cars
(:meth:`~sophy.env.batched_race.BatchedRace.launch`) and seats their drivers with a
:class:`Lineup` (:meth:`Race.seat`), the only place drivers are assigned::

    race = Race(track, car, n_worlds, n_cars, reward, ref)
    race.launch(cars, s, lateral, speed, heading, active=active, agent=agent, ghost=False)
    race.seat(cars, Lineup.of(ai=(opponents, paces)))
    step = race.step(agent_actions)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sophy.agent.policy import Policy
from sophy.env.batched_race import BatchedRace, IdleDriver
from sophy.env.delay import DelayConfig
from sophy.env.features import FeatureConfig
from sophy.env.rewards import RewardConfig
from sophy.scenarios.opponents import MixedDriver
from sophy.sim.car import CarParams
from sophy.sim.reference import ReferenceLap
from sophy.sim.track import Track

_NONE = np.zeros(0, np.int64)


@dataclass
class Lineup:
    """Who drives some non-agent cars (flat indices): the built-in AI at a pace each, PID drivers
    holding an offset (m, + left) at a speed (m/s), and policies. A car in none drives nothing."""

    ai: np.ndarray = field(default_factory=lambda: _NONE)
    ai_pace: np.ndarray = field(default_factory=lambda: np.zeros(0))
    pid: np.ndarray = field(default_factory=lambda: _NONE)
    pid_offset_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    pid_speed_mps: np.ndarray = field(default_factory=lambda: np.zeros(0))
    policies: list[tuple[np.ndarray, Policy]] = field(default_factory=list)

    @classmethod
    def of(cls, ai=None, pid=None, policies=()) -> "Lineup":
        """``ai=(cars, paces)``, ``pid=(cars, offsets, speeds)``, ``policies=[(cars, policy), ...]``."""
        ai_cars, ai_pace = ai if ai is not None else (_NONE, ())
        pid_cars, offset, speed = pid if pid is not None else (_NONE, (), ())
        arr = lambda v, t=np.float64: np.asarray(v, t).reshape(-1)  # noqa: E731
        return cls(arr(ai_cars, np.int64), arr(ai_pace), arr(pid_cars, np.int64), arr(offset), arr(speed),
                   [(arr(c, np.int64), p) for c, p in policies])


class Race(BatchedRace):
    """A :class:`~sophy.env.batched_race.BatchedRace` whose non-agent cars have drivers."""

    def __init__(self, track: Track, car: CarParams, n_worlds: int, n_cars: int, reward: RewardConfig,
                 ref: ReferenceLap, features: FeatureConfig | None = None, delay: DelayConfig | None = None,
                 seed: int = 0, driver_seed: int | None = None):
        super().__init__(track, car, n_worlds, n_cars, np.zeros((n_worlds, n_cars), bool), reward, features=features,
                         delay=delay, opponents=IdleDriver(n_worlds, n_cars), time_limit_s=None, seed=seed)
        self.ref = ref
        self.drivers = MixedDriver(self.world, ref, self.features, seed=seed if driver_seed is None else driver_seed)
        self.opponents = self.drivers

    def seat(self, cars: np.ndarray, lineup: Lineup) -> None:
        """Clear the drivers of ``cars``, then seat ``lineup``'s."""
        d = self.drivers
        d.clear(np.asarray(cars, np.int64))
        if lineup.ai.size:
            d.assign_ai(lineup.ai, lineup.ai_pace)
        if lineup.pid.size:
            d.assign_pid(lineup.pid, lineup.pid_offset_m, lineup.pid_speed_mps)
        for policy_cars, policy in lineup.policies:
            if policy_cars.size:
                d.assign_policy(policy_cars, policy)
