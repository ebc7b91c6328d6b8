"""``sophy/Race-v0``: one agent car on a sophy track, alone or against the built-in AI.

## Description
The agent drives one car of a batched multi-car simulator at 10 Hz (each step is 0.1 s, six
physics frames of 1/60 s). It sees GT Sophy's features (docs/paper.md §3, ``sophy env describe``)
and is rewarded by the weighted sum of the eight reward components of the track's reward table
(docs/paper.md §4, Extended Data Table 1).

## Action space
``Box(-1, 1, (2,), float32)``: steering (+ left) and a combined pedal (+ throttle, - brake).

## Observation space
``Box(-5, 5, (obs_dim,), float32)``: every feature standardised from its declared range as if
uniform (mean 0, std 1), then clipped to +-5. ``obs_dim`` is 626 with the default features.

## Rewards
``sum_k w_k * component_k`` over ``progress, off_course, off_course_linear, wall, tyre_slip,
passing, collision, rear_end, unsporting``; each component is in ``info["reward_components"]``.

## Starting state
The agent starts at a uniformly random point of the track, near the racing line, at 30-90 % of
the reference-lap speed there. With ``scenario="race"``, ``n_opponents`` built-in AI cars start
within 30 m behind to 60 m ahead of it, at least 9 m apart, at 70-90 % of the reference speed,
each with its own sampled pace. Every reset draws new randomness.

## Episode end
A continuing task: never terminated; truncated at ``time_limit_s`` (150 s, 1500 steps).

## Arguments
``track`` (a name, CSV or YAML path), ``car`` (default: the track's), ``reward`` (a table name,
a dict or a ``RewardConfig``; default: the track's), ``scenario`` (``time_trial`` for 1v0,
``race`` for 1vN), ``n_opponents`` (race only, 1..19), ``delay_ms`` (perception delay, 0-250),
``jitter_prob``, ``time_limit_s``, ``render_mode`` (``rgb_array``), ``seed``.

## Info
``reward_components`` (dict), ``lap_completed``, ``last_lap_time`` and ``best_lap_time`` (s, or
None before the first timed or valid lap),
``laps_completed``, ``off_course``, ``wall_contact``, ``car_contact``, ``off_course_time``,
``wall_time``, ``delayed``.

## Version history
- v0: first release.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from sophy.core.errors import SophyInputError
from sophy.env.batched_race import BatchedRace
from sophy.env.delay import DelayConfig
from sophy.env.features import CLIP
from sophy.env.render import TopDownRenderer
from sophy.env.rewards import load_reward
from sophy.sim.car import get_car
from sophy.sim.ai import BuiltinAI
from sophy.sim.reference import reference_lap
from sophy.sim.track_io import get_track

SCENARIOS = ("time_trial", "race")


class RaceEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        track: str = "maggiore",
        car: str | None = None,
        reward=None,
        scenario: str = "time_trial",
        n_opponents: int = 3,
        delay_ms: float = 0.0,
        jitter_prob: float = 0.0,
        time_limit_s: float = 150.0,
        render_mode: str | None = None,
        seed: int | None = None,
    ):
        if scenario not in SCENARIOS:
            raise SophyInputError(f"unknown scenario {scenario!r}; Race-v0 has {', '.join(SCENARIOS)}")
        if scenario == "race" and not 1 <= n_opponents <= 19:
            raise SophyInputError(f"n_opponents must be in 1..19, got {n_opponents}")
        if render_mode not in (None, "rgb_array"):
            raise SophyInputError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.track = get_track(track)
        self.car = get_car(car or self.track.default_car)
        self.reward_config = load_reward(reward if reward is not None else self.track.default_reward)
        self.scenario = scenario
        n_cars = 1 + (n_opponents if scenario == "race" else 0)
        agent_mask = np.zeros((1, n_cars), bool)
        agent_mask[0, 0] = True
        self.ref = reference_lap(self.track, self.car)
        self._seed = 0 if seed is None else int(seed)
        race = BatchedRace(
            self.track, self.car, 1, n_cars, agent_mask, self.reward_config,
            delay=DelayConfig(perception_ms=delay_ms, jitter_prob=jitter_prob),
            opponents=_NoOpponents(), time_limit_s=time_limit_s, seed=self._seed,
        )
        if n_cars > 1:
            race.opponents = BuiltinAI(race.world, ref=self.ref, seed=self._seed + 7)
        self.race = race
        self.render_mode = render_mode
        self.observation_space = gym.spaces.Box(-CLIP, CLIP, (race.obs_dim,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._renderer = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed if seed is not None else None)
        if seed is None and not hasattr(self, "_seeded"):
            self.np_random, _ = gym.utils.seeding.np_random(self._seed)
        self._seeded = True
        rng = self.np_random
        w = self.race.world
        L = self.track.length_m
        n = w.n_cars
        s = np.zeros(n)
        lat = np.zeros(n)
        speed = np.zeros(n)
        s[0] = rng.uniform(0, L)
        idx0 = int(s[0] / self.track.ds_m) % self.track.n_points
        lat[0] = self.ref.offset[idx0] + rng.uniform(-1.0, 1.0)
        speed[0] = rng.uniform(0.3, 0.9) * self.ref.speed[idx0]
        if n > 1:
            offsets = _spaced_offsets(rng, n - 1, -30.0, 60.0, 9.0)
            s[1:] = s[0] + offsets
            idx = (np.mod(s[1:], L) / self.track.ds_m).astype(int) % self.track.n_points
            lat[1:] = np.clip(self.ref.offset[idx] + rng.uniform(-2.5, 2.5, n - 1), -4.5, 4.5)
            speed[1:] = rng.uniform(0.7, 0.9, n - 1) * self.ref.speed[idx]
            self.race.opponents.rng = np.random.default_rng(int(rng.integers(2**31)))
            self.race.opponents.resample()
        self.race.delay.rng = np.random.default_rng(int(rng.integers(2**31)))
        heading = rng.normal(0.0, 0.02, n)
        obs = self.race.reset(np.ones((1, n), bool), s[None], lat[None], speed[None], heading[None])
        self._last_obs = obs[0]
        return obs[0], self._info(None)

    def step(self, action):
        a = np.asarray(action, np.float32).reshape(1, 2)
        out = self.race.step(a)
        self._last = out
        info = self._info(out)
        return out.obs[0], float(out.reward[0]), False, bool(out.truncated[0]), info

    def _info(self, out) -> dict:
        if out is None:
            return {"reward_components": {}}
        info = {k: v[0].item() for k, v in out.info.items()}
        for key in ("last_lap_time", "best_lap_time"):  # None until a (valid) lap is timed
            if not np.isfinite(info[key]):
                info[key] = None
        info["reward_components"] = {k: float(v[0]) for k, v in out.components.items()}
        return info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = TopDownRenderer(self.track)
        return self._renderer.frame(self.race.world, 0, highlight=[0])


class _NoOpponents:
    """Placeholder driver for a world without opponents (the agent's action overrides it)."""

    def actions(self):
        return np.zeros((1, 1, 2))


def _spaced_offsets(rng: np.random.Generator, k: int, lo: float, hi: float, gap: float) -> np.ndarray:
    """``k`` distinct offsets in [lo, hi] from the agent (at 0), each pair at least ``gap`` apart."""
    slots = np.arange(lo, hi + 1e-9, gap)
    slots = slots[np.abs(slots) >= gap]
    if len(slots) < k:  # a big field: extend the range forward
        slots = np.concatenate([slots, hi + gap * np.arange(1, k - len(slots) + 1)])
    pick = np.sort(rng.choice(len(slots), size=k, replace=False))
    return slots[pick] + rng.uniform(-0.3, 0.3, k) * gap * 0.5
