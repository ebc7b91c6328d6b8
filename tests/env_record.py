"""A recorded 150-step race of the env: what the agent learns from (observations, rewards and
each reward component), ``data/env_race_racing_ai.npz``, recorded when the built-in AI became a
racer (first recorded on e7e8e02, before the race's set-up moved into one owner), and replayed
by ``tests/test_trajectories.py``.

Maggiore, two worlds of 8 cars: cars 0-3 of each world are agents on smoothed random actions
with a forward bias and the paper's delays, cars 4-7 the built-in AI. ``python
tests/env_record.py OUT.npz`` writes the file.
"""

from __future__ import annotations

import sys

import numpy as np

STEPS = 150
WORLDS, CARS, AGENTS = 2, 8, 4
OBS_EVERY = 10  # the file keeps the observations of every this many steps (the rewards of all)


def build_race(car=None):
    """The recorded race on today's API: the one function to follow an API change. ``car``
    replaces the track's car (a changed constant)."""
    from sophy.env.batched_race import BatchedRace
    from sophy.env.delay import DelayConfig
    from sophy.env.rewards import load_reward
    from sophy.sim.car import get_car
    from sophy.sim.track_io import get_track

    track = get_track("maggiore")
    agents = np.zeros((WORLDS, CARS), bool)
    agents[:, :AGENTS] = True
    delay = DelayConfig(perception_ms=20.0, action_ms=50.0, jitter_prob=0.1)
    return BatchedRace(track, car or get_car(track.default_car), WORLDS, CARS, agents, load_reward("maggiore"),
                       delay=delay, seed=3)


def record(start_ulps: int = 0, car=None) -> dict[str, np.ndarray]:
    """The run's arrays; ``start_ulps`` moves every car's start that many floats up
    (``np.nextafter``, what a CPU's different rounding does to a state)."""
    race = build_race(car)
    i = np.arange(CARS)
    s = np.tile(-9.0 * i - 20.0, (WORLDS, 1)) - np.arange(WORLDS)[:, None] * 3.0
    lateral = np.tile(np.where(i % 2 == 0, 1.5, -1.5), (WORLDS, 1))
    speed = np.full((WORLDS, CARS), 30.0)
    for _ in range(start_ulps):
        s, lateral, speed = (np.nextafter(a, np.inf) for a in (s, lateral, speed))
    obs0 = race.reset(np.ones((WORLDS, CARS), bool), s, lateral, speed=speed)
    rng = np.random.default_rng(7)
    noise = np.zeros((race.n_agents, 2))
    obs, reward, comps = [obs0], [], {}
    for _ in range(STEPS):
        noise = 0.8 * noise + 0.2 * rng.uniform(-1.0, 1.0, noise.shape)
        step = race.step(np.clip(noise + np.array([0.0, 0.6]), -1.0, 1.0))
        obs.append(step.obs)
        reward.append(step.reward)
        for name, v in step.components.items():
            comps.setdefault(name, []).append(np.asarray(v))
    out = {"obs": np.stack(obs), "reward": np.stack(reward)}
    out.update({f"component/{k}": np.stack(v) for k, v in comps.items()})
    return out


def kept(run: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """What the file keeps of a run."""
    return {k: (v[::OBS_EVERY] if k == "obs" else v) for k, v in run.items()}


if __name__ == "__main__":
    run = record()
    np.savez_compressed(sys.argv[1], **(run if "--full" in sys.argv else kept(run)))
