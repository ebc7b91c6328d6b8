"""The hybrid driver: the teacher proposes, the critics choose (``algo.teacher_role: proposal``).

:class:`Proposer` asks noiseless built-in AIs (the teacher at its pace, and at each factor of
``algo.proposal_paces``) for their actions in the present state of some cars of a world: the
candidates beside the policy's own. :meth:`sophy.agent.policy.Policy.choose` picks among them by
the critics' pessimistic value. Rollouts drive their learning cars this way, store the teacher's
candidates at each transition's next state for the critics' target, and evaluate the choice;
:class:`HybridDriver` is the same choice as a racing driver, rebuilt from a checkpoint (the actor,
the critics and the teacher's pace), for ``sophy race``, ``sophy select`` and the benches::

    driver = load_driver("runs/.../checkpoints/best")   # a HybridDriver for a proposal run
    driver.bind(race.world, ref)                        # the teacher over that race's cars
    actions = driver.act(obs, explore=False, cars=cars)
"""

from __future__ import annotations

import os

import numpy as np

from sophy.agent.policy import Policy
from sophy.scenarios.teacher import fastest_clean_pace, make_teacher
from sophy.sim.reference import ReferenceLap, reference_lap
from sophy.sim.world import World

MAX_PACE = 1.05  # the built-in AI's own bound


class Proposer:
    """The teacher's candidate actions for cars of ``world``: one noiseless AI per pace factor."""

    def __init__(self, world: World, ref: ReferenceLap, pace: float, factors: list[float] | tuple[float, ...] = (1.0,)):
        self.world, self.pace = world, float(pace)
        self.paces = [min(self.pace * float(f), MAX_PACE) for f in factors]
        self.teachers = [make_teacher(world, ref, p) for p in self.paces]

    @property
    def count(self) -> int:
        return len(self.teachers)

    def actions(self, cars: np.ndarray) -> np.ndarray:
        """``[len(cars), P, 2]`` float32: each teacher's action in each car's present state."""
        cars = np.asarray(cars, np.int64)
        out = np.empty((cars.size, len(self.teachers), 2), np.float32)
        for k, teacher in enumerate(self.teachers):
            out[:, k] = teacher.actions(cars).reshape(-1, 2)[cars]
        return out


class HybridDriver:
    """A racing driver that executes, car by car, the better of its actor's action and the
    teacher's by its critics (the proposal run's deployed driver), or for a residual run
    (``teacher_role: residual``) the teacher's action plus its bounded residual. Until
    :meth:`bind` gives it a world, or with ``actor_only``, it drives as its actor alone.
    ``rl_share`` counts how often the actor's action was the one taken."""

    def __init__(self, policy: Policy, teacher_pace: float | None, track_name: str | None = None,
                 actor_only: bool = False):
        self.residual = policy.config.residual
        if policy.critics is None and not self.residual:
            raise ValueError("a hybrid driver needs a policy with critics (a teacher_role: proposal checkpoint)")
        self.policy, self.teacher_pace, self.track_name = policy, teacher_pace, track_name
        self.actor_only = actor_only
        self.proposer: Proposer | None = None
        self.chosen_rl = 0
        self.chosen = 0

    # what callers that know a Policy read
    @property
    def version(self) -> int:
        return self.policy.version

    @property
    def obs_dim(self) -> int:
        return self.policy.obs_dim

    @property
    def config(self):
        return self.policy.config

    def bind(self, world: World, ref: ReferenceLap | None = None) -> None:
        """The teacher over ``world``'s cars, at the pace the run trained with when the world's
        track is that run's, else at the AI's fastest clean pace there."""
        if self.actor_only:
            return
        pace = self.teacher_pace
        if pace is None or (self.track_name is not None and world.track.name != self.track_name):
            pace = fastest_clean_pace(world.track, world.car).pace
        self.proposer = Proposer(world, ref or reference_lap(world.track, world.car), pace,
                                 [1.0] if self.residual else self.policy.config.proposal_paces)

    def act(self, obs: np.ndarray, explore: bool = False, cars: np.ndarray | None = None) -> np.ndarray:
        """Actions for ``obs``, the observations of the world's cars ``cars`` (flat indices)."""
        action = self.policy.act(obs, explore=explore)
        if self.proposer is None or cars is None or len(obs) == 0:
            return action
        if self.residual:
            return self.policy.on_teacher(self.proposer.actions(cars)[:, 0], action)
        chosen, index = self.policy.choose(obs, action, self.proposer.actions(cars), soft=False)
        self.chosen += index.size
        self.chosen_rl += int((index == 0).sum())
        return chosen

    @property
    def rl_share(self) -> float:
        """The share of the actor's actions among those this driver executed with a proposal."""
        return self.chosen_rl / self.chosen if self.chosen else float("nan")


def drive(driver, obs: np.ndarray, cars: np.ndarray) -> np.ndarray:
    """The exploit actions of ``driver`` (a :class:`~sophy.agent.policy.Policy` or a
    :class:`HybridDriver`) for the cars ``cars`` whose observations are ``obs``."""
    if isinstance(driver, HybridDriver):
        return driver.act(obs, explore=False, cars=cars)
    return driver.act(obs, explore=False)


def bind(driver, world: World, ref: ReferenceLap | None = None) -> None:
    """Give a hybrid driver its teacher over ``world``; a plain policy needs none."""
    if isinstance(driver, HybridDriver):
        driver.bind(world, ref)


def load_driver(path: str | os.PathLike, actor_only: bool = False, seed: int = 0) -> Policy | HybridDriver:
    """The deployed driver of a checkpoint (file or folder): the hybrid of a proposal run (its
    actor, its critics and the teacher's pace it trained with), else the policy. ``actor_only``
    makes the hybrid drive as its actor alone."""
    from sophy.agent.qr_sac import load_checkpoint

    policy = Policy.from_checkpoint(path, seed=seed)
    if policy.critics is None and not policy.config.residual:
        return policy
    extra = load_checkpoint(path).get("extra", {})
    pace = extra.get("teacher_pace")
    track_name = extra.get("track")
    return HybridDriver(policy, None if pace is None else float(pace), track_name, actor_only=actor_only)


def act_in_env(driver, env, observations):
    """The exploit actions of ``driver`` in sophy's own envs: a gymnasium ``RaceEnv`` (one
    observation in, one action out) or a PettingZoo ``RaceParallelEnv`` (dicts by agent name,
    ``car_i`` being the world's car ``i``). A hybrid driver is bound to the env's world first."""
    base = getattr(env, "unwrapped", env)
    race = base.race
    if isinstance(driver, HybridDriver) and (driver.proposer is None or driver.proposer.world is not race.world):
        driver.bind(race.world, base.ref)
    if isinstance(observations, dict):
        names = list(observations)
        cars = np.array([int(name.rsplit("_", 1)[1]) for name in names], np.int64)
        actions = drive(driver, np.stack([observations[n] for n in names]).astype(np.float32), cars)
        return {name: action for name, action in zip(names, actions)}
    return drive(driver, np.asarray(observations, np.float32)[None], np.asarray(race.agent_cars[:1], np.int64))[0]
