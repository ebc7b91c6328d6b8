"""A PettingZoo ``ParallelEnv`` over one world of :class:`~sophy.env.batched_race.BatchedRace`.

Agents ``car_0 .. car_{k-1}`` are policy cars; ``n_opponents`` more cars are driven by the
built-in AI. Each agent has the spaces of ``sophy/Race-v0`` (626 standardised features by
default; steering and pedal in [-1, 1]) and is rewarded by the track's reward table, with every
component in ``infos[agent]["reward_components"]``. The race is a continuing task: agents are
never terminated, and all are truncated together at ``time_limit_s``, after which ``agents`` is
empty. Each reset launches the field as a pack a random place on the lap: every car 10 m behind
the one before, alternately either side of the racing line, at 50-80 % of the reference speed.

    from sophy.env.pettingzoo_env import RaceParallelEnv
    env = RaceParallelEnv(track="maggiore", n_agents=4, n_opponents=4)
    obs, infos = env.reset(seed=0)
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}
        obs, rewards, terminations, truncations, infos = env.step(actions)
"""

from __future__ import annotations

import functools

import gymnasium as gym
import numpy as np
from pettingzoo import ParallelEnv

from sophy.core.errors import SophyInputError
from sophy.env.batched_race import BatchedRace, IdleDriver
from sophy.env.features import CLIP
from sophy.env.rewards import load_reward
from sophy.sim.car import get_car
from sophy.sim.ai import BuiltinAI
from sophy.sim.reference import reference_lap
from sophy.sim.track_io import get_track

PACK_GAP_M = 10.0


class RaceParallelEnv(ParallelEnv):
    metadata = {"name": "sophy_race_v0", "render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, track: str = "maggiore", car: str | None = None, reward=None, n_agents: int = 2,
                 n_opponents: int = 2, time_limit_s: float = 150.0, render_mode: str | None = None,
                 seed: int | None = None):
        if n_agents < 1 or n_opponents < 0 or n_agents + n_opponents > 20:
            raise SophyInputError("n_agents must be >= 1, n_opponents >= 0, and 20 cars at most")
        if render_mode not in (None, "rgb_array"):
            raise SophyInputError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.track = get_track(track)
        self.car = get_car(car or self.track.default_car)
        self.ref = reference_lap(self.track, self.car)
        n = n_agents + n_opponents
        mask = np.zeros((1, n), bool)
        mask[0, :n_agents] = True
        self.race = BatchedRace(self.track, self.car, 1, n, mask,
                                load_reward(reward if reward is not None else self.track.default_reward),
                                opponents=IdleDriver(1, n), time_limit_s=time_limit_s, seed=0 if seed is None else seed)
        if n_opponents:
            self.race.opponents = BuiltinAI(self.race.world, ref=self.ref, seed=0 if seed is None else seed + 7)
        self.possible_agents = [f"car_{i}" for i in range(n_agents)]
        self.agents: list[str] = []
        self.render_mode = render_mode
        self._rng = np.random.default_rng(seed)
        self._renderer = None

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent: str) -> gym.spaces.Box:
        return gym.spaces.Box(-CLIP, CLIP, (self.race.obs_dim,), np.float32)

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent: str) -> gym.spaces.Box:
        return gym.spaces.Box(-1.0, 1.0, (2,), np.float32)

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        rng, tr, w = self._rng, self.track, self.race.world
        n = w.n_cars
        s = rng.uniform(0, tr.length_m) - PACK_GAP_M * np.arange(n)
        idx = (np.mod(s, tr.length_m) / tr.ds_m).astype(int) % tr.n_points
        side = np.where(np.arange(n) % 2 == 0, 1.5, -1.5)
        half = np.minimum(tr.width_left[idx], tr.width_right[idx]) - self.car.width_m / 2 - 0.5
        lateral = np.clip(self.ref.offset[idx] + side, -half, half)
        speed = rng.uniform(0.5, 0.8) * self.ref.speed[idx]
        if isinstance(self.race.opponents, BuiltinAI):
            self.race.opponents.rng = np.random.default_rng(int(rng.integers(2**31)))
            self.race.opponents.resample()
        obs = self.race.reset(np.ones((1, n), bool), s[None], lateral[None], speed[None], 0.0)
        self.agents = self.possible_agents[:]
        return {a: obs[k] for k, a in enumerate(self.agents)}, {a: {} for a in self.agents}

    def step(self, actions: dict):
        if not self.agents:
            raise RuntimeError("step() after every agent is done: call reset()")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for {', '.join(missing)}")
        out = self.race.step(np.stack([np.asarray(actions[a], np.float32).reshape(2) for a in self.possible_agents]))
        agents = self.agents
        obs = {a: out.obs[k] for k, a in enumerate(agents)}
        rewards = {a: float(out.reward[k]) for k, a in enumerate(agents)}
        terminations = {a: False for a in agents}
        truncations = {a: bool(out.truncated[k]) for k, a in enumerate(agents)}
        infos = {}
        for k, a in enumerate(agents):
            info = {key: v[k].item() for key, v in out.info.items()}
            info["reward_components"] = {c: float(v[k]) for c, v in out.components.items()}
            infos[a] = info
        self.agents = [a for a in agents if not truncations[a]]
        return obs, rewards, terminations, truncations, infos

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from sophy.env.render import TopDownRenderer

        if self._renderer is None:
            self._renderer = TopDownRenderer(self.track)
        return self._renderer.frame(self.race.world, 0, highlight=list(range(len(self.possible_agents))))

    def close(self):
        self._renderer = None
