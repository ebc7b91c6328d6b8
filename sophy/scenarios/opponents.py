"""The opponent population and the driver that runs a mixed field.

The population (docs/paper.md §6) holds the built-in AI (pace sampled per car), frozen snapshots of
this run (added every ``snapshots.every_epochs`` epochs, the newest ``keep`` kept), and policies
named in config by checkpoint path or MLflow model URI. Each opponent car draws one of them by
weight; PID opponents are chosen by the scenario, not drawn.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sophy.agent.config import QRSACConfig
from sophy.agent.policy import Policy
from sophy.core.errors import SophyInputError
from sophy.env.features import FeatureComputer
from sophy.scenarios.hybrid import bind, drive, load_driver
from sophy.sim.ai import BuiltinAI, PIDDriver
from sophy.sim.reference import ReferenceLap
from sophy.sim.world import World

KIND_NONE, KIND_AI, KIND_PID, KIND_POLICY = 0, 1, 2, 3


@dataclass
class BuiltinAIConfig:
    weight: float = 0.7
    pace: list[float] = field(default_factory=lambda: [0.84, 0.92])
    skill_std: float = 0.015


@dataclass
class SnapshotConfig:
    weight: float = 0.3
    every_epochs: int = 5
    keep: int = 5


@dataclass
class OpponentsConfig:
    builtin_ai: BuiltinAIConfig = field(default_factory=BuiltinAIConfig)
    snapshots: SnapshotConfig = field(default_factory=SnapshotConfig)
    #: ``[{uri: <checkpoint path or models:/ URI>, weight: w}, ...]``
    policies: list[dict[str, Any]] = field(default_factory=list)

    def __post_init__(self) -> None:
        for p in self.policies:
            if not isinstance(p, dict) or "uri" not in p:
                raise SophyInputError("opponents.policies: each entry needs a 'uri' (checkpoint path or MLflow model URI)")
        if self.builtin_ai.weight < 0 or self.snapshots.weight < 0:
            raise SophyInputError("opponents: weights must be >= 0")


class Population:
    """Frozen opponents by key: ``snapshot:<epoch>`` or ``named:<index>``, with draw weights."""

    def __init__(self, config: OpponentsConfig, obs_dim: int, algo: QRSACConfig):
        self.config = config
        self.obs_dim, self.algo = obs_dim, algo
        self.snapshots: list[tuple[int, dict]] = []
        self.named: list[Policy] = []
        for i, entry in enumerate(config.policies):
            # MLflow URIs were resolved to local paths by the caller (reports.run_store.local_path)
            policy = load_driver(str(entry.get("path") or entry["uri"]))  # a proposal run races as its hybrid
            if policy.obs_dim != obs_dim:
                raise SophyInputError(
                    f"opponents.policies[{i}]: {entry['uri']} sees {policy.obs_dim} features, this run has {obs_dim}")
            self.named.append(policy)

    def add_snapshot(self, epoch: int, weights: dict) -> None:
        self.snapshots.append((epoch, {k: v.clone() for k, v in weights.items()}))
        self.snapshots = self.snapshots[-max(1, self.config.snapshots.keep):]

    def state(self) -> dict:
        return {"snapshots": [(e, w) for e, w in self.snapshots]}

    def load_state(self, state: dict) -> None:
        self.snapshots = list(state.get("snapshots", []))

    def choices(self) -> tuple[list[str], np.ndarray]:
        keys, weights = ["ai"], [self.config.builtin_ai.weight]
        for epoch, _ in self.snapshots:
            keys.append(f"snapshot:{epoch}")
            weights.append(self.config.snapshots.weight / len(self.snapshots))
        for i, entry in enumerate(self.config.policies):
            keys.append(f"named:{i}")
            weights.append(float(entry.get("weight", 0.1)))
        w = np.asarray(weights, float)
        if w.sum() <= 0:
            w = np.ones_like(w)
        return keys, w / w.sum()

    def policy(self, key: str, seed: int = 0) -> Policy:
        kind, _, ref = key.partition(":")
        if kind == "named":
            return self.named[int(ref)]
        for epoch, weights in self.snapshots:
            if f"{epoch}" == ref:
                p = Policy(self.obs_dim, 2, self.algo, seed=seed)
                p.load_weights(weights, version=epoch)
                return p
        raise KeyError(key)


class MixedDriver:
    """Drives every non-agent car of a world by its assigned kind, in batched calls per kind."""

    def __init__(self, world: World, ref: ReferenceLap, features: FeatureComputer, seed: int = 0):
        self.world, self.features = world, features
        self.kind = np.zeros(world.n, np.int8)
        self.policy_slot = np.full(world.n, -1)
        self.policies: dict[int, Policy] = {}
        self.ai = BuiltinAI(world, ref=ref, seed=seed)
        self.ref = ref
        self.pid = PIDDriver(world)
        self._pid_offset = np.zeros(world.n)
        self._pid_speed = np.full(world.n, 30.0)

    def assign_ai(self, cars: np.ndarray, pace: np.ndarray) -> None:
        self.kind[cars] = KIND_AI
        mask = np.zeros(self.world.n, bool)
        mask[cars] = True
        self.ai.resample(mask)
        self.ai.pace[cars] = pace

    def assign_pid(self, cars: np.ndarray, offset_m: np.ndarray, speed_mps: np.ndarray) -> None:
        self.kind[cars] = KIND_PID
        self._pid_offset[cars] = offset_m
        self._pid_speed[cars] = speed_mps
        self.pid.set_targets(self._pid_offset.reshape(self.world.n_worlds, -1), self._pid_speed.reshape(self.world.n_worlds, -1))

    def assign_policy(self, cars: np.ndarray, policy) -> None:
        """Seat a :class:`Policy` or a hybrid driver (``sophy.scenarios.hybrid``, bound here to
        this world's cars) on ``cars``."""
        bind(policy, self.world, self.ref)
        slot = max(self.policies, default=-1) + 1
        self.policies[slot] = policy
        self.kind[cars] = KIND_POLICY
        self.policy_slot[cars] = slot

    def clear(self, cars: np.ndarray) -> None:
        self.kind[cars] = KIND_NONE
        self.policy_slot[cars] = -1
        used = set(self.policy_slot[self.policy_slot >= 0].tolist())
        self.policies = {k: v for k, v in self.policies.items() if k in used}

    def actions(self) -> np.ndarray:
        w = self.world
        out = np.zeros((w.n, 2))
        for kind, driver in ((KIND_AI, self.ai), (KIND_PID, self.pid)):
            cars = np.flatnonzero(self.kind == kind)
            if cars.size:
                out[cars] = driver.actions(cars).reshape(w.n, 2)[cars]
        for slot, policy in self.policies.items():
            cars = np.flatnonzero((self.kind == KIND_POLICY) & (self.policy_slot == slot))
            if cars.size:
                out[cars] = drive(policy, self.features(cars), cars)
        return out.reshape(w.n_worlds, w.n_cars, 2)
