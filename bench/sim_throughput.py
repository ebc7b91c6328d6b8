"""Simulator throughput on one core: agent car-steps/s with the built-in AI driving every car.

Run: ``python bench/sim_throughput.py``. Prints a table, then one JSON line of figures last.
A car-step is one car advanced by one agent step (0.1 s, 6 physics frames). The real-time factor
compares against a 20-car game at 10 Hz (200 car-steps/s).

Each figure is the best of two runs. To compare commits, run this file in a checkout of each,
interleaved, in the same hour (the host's speed varies from hour to hour). The first-step latency is a fresh process's time from import to its first env step done, once with
an empty numba cache (the compile, as on a fresh install) and once with the cache it left.
"""

from __future__ import annotations

import os

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from sophy.sim.car import get_car  # noqa: E402
from sophy.sim.ai import BuiltinAI  # noqa: E402
from sophy.sim.track_io import get_track  # noqa: E402
from sophy.sim.world import World  # noqa: E402

GOAL_SIM = 200_000
GOAL_ENV = 100_000
REAL_TIME_CAR_STEPS = 200.0  # 20 cars at 10 Hz


def measure(n_worlds: int, n_cars: int = 20, steps: int = 200, track: str = "maggiore") -> dict:
    tr = get_track(track)
    world = World(tr, get_car(tr.default_car), n_worlds, n_cars)
    s = np.linspace(0, tr.length_m, n_worlds * n_cars, endpoint=False).reshape(n_worlds, n_cars)
    world.reset(np.ones((n_worlds, n_cars), bool), s=s, speed=30.0)
    ai = BuiltinAI(world, seed=0)
    for _ in range(10):
        world.step(ai.actions())
    t_ai = t_sim = 0.0
    for _ in range(steps):
        t0 = time.perf_counter()
        actions = ai.actions()
        t1 = time.perf_counter()
        world.step(actions)
        t2 = time.perf_counter()
        t_ai += t1 - t0
        t_sim += t2 - t1
    car_steps = n_worlds * n_cars * steps
    return {
        "worlds": n_worlds,
        "cars": n_cars,
        "sim_car_steps_per_s": car_steps / t_sim,
        "sim_plus_ai_car_steps_per_s": car_steps / (t_sim + t_ai),
        "ms_per_step_sim": 1e3 * t_sim / steps,
        "ms_per_step_ai": 1e3 * t_ai / steps,
        "real_time_factor": car_steps / (t_sim + t_ai) / REAL_TIME_CAR_STEPS,
    }


class _Idle:
    """Opponent driver for a field of agent cars only (its actions are all overridden)."""

    def __init__(self, shape):
        self.zeros = np.zeros(shape)

    def actions(self):
        return self.zeros


def measure_env(n_worlds: int = 16, n_cars: int = 20, steps: int = 100, track: str = "maggiore") -> dict:
    """The full env step (simulator, features and rewards) with every car an agent car."""
    from sophy.env.batched_race import BatchedRace
    from sophy.env.rewards import load_reward

    tr = get_track(track)
    race = BatchedRace(tr, get_car(tr.default_car), n_worlds, n_cars, np.ones((n_worlds, n_cars), bool),
                       load_reward(tr.default_reward), opponents=_Idle((n_worlds, n_cars, 2)), seed=0)
    s = np.linspace(0, tr.length_m, n_worlds * n_cars, endpoint=False).reshape(n_worlds, n_cars)
    race.reset(np.ones((n_worlds, n_cars), bool), s, speed=30.0)
    driver = BuiltinAI(race.world, seed=0)  # agent actions that drive like a racer; not timed
    for _ in range(5):
        race.step(driver.actions().reshape(-1, 2))
    for k in race.timers:
        race.timers[k] = 0.0
    total = 0.0
    for _ in range(steps):
        a = driver.actions().reshape(-1, 2)
        t0 = time.perf_counter()
        race.step(a)
        total += time.perf_counter() - t0
    car_steps = n_worlds * n_cars * steps
    return {
        "env_car_steps_per_s": car_steps / total,
        "ms_per_step": 1e3 * total / steps,
        **{f"ms_per_step_{k}": 1e3 * v / steps for k, v in race.timers.items()},
    }


FIRST_STEP = """
import time
t0 = time.perf_counter()
import numpy as np
from sophy.env.batched_race import BatchedRace
from sophy.env.rewards import load_reward
from sophy.sim.car import get_car
from sophy.sim.track_io import get_track
tr = get_track("maggiore")
race = BatchedRace(tr, get_car(tr.default_car), 16, 20, np.ones((16, 20), bool), load_reward(tr.default_reward), seed=0)
race.reset(np.ones((16, 20), bool), np.linspace(0, tr.length_m, 320, endpoint=False).reshape(16, 20), speed=30.0)
t1 = time.perf_counter()
race.step(np.zeros((320, 2)))
print(time.perf_counter() - t0, time.perf_counter() - t1)
"""


def first_step_latency() -> dict:
    """Seconds from import to the first env step in a fresh process: cold (empty numba cache) and
    warm (the cache the cold run wrote), and of those the first step itself."""
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for label in ("cold", "warm"):
            run = subprocess.run([sys.executable, "-c", FIRST_STEP], env=env, capture_output=True, text=True, check=True)
            total, step = map(float, run.stdout.split()[-2:])
            out[f"first_step_s_{label}"] = round(step, 2)
            out[f"import_to_first_step_s_{label}"] = round(total, 2)
    return out


def best_of(fn, key: str, reps: int = 2, **kwargs) -> dict:
    """The run with the highest ``key`` of ``reps`` (the least disturbed by the machine)."""
    return max((fn(**kwargs) for _ in range(reps)), key=lambda r: r[key])


def main() -> None:
    latency = first_step_latency()
    print(f"first env step in a fresh process: {latency['first_step_s_cold']:.2f} s compiling (empty cache), "
          f"{latency['first_step_s_warm']:.2f} s from the cache")
    e = best_of(measure_env, "env_car_steps_per_s")
    print(f"16x20 env step: {e['env_car_steps_per_s']:.0f} car-steps/s, {e['ms_per_step']:.2f} ms/step "
          f"(sim {e['ms_per_step_env_sim']:.2f}, features {e['ms_per_step_env_features']:.2f}, "
          f"rewards {e['ms_per_step_env_rewards']:.2f})")
    sims = {}
    for n in (1, 16, 64):
        r = sims[n] = best_of(measure, "sim_car_steps_per_s", n_worlds=n, steps=200 if n < 64 else 60)
        print(f"{r['worlds']:>2}x{r['cars']}: sim {r['sim_car_steps_per_s']:>9.0f} car-steps/s, "
              f"sim+AI {r['sim_plus_ai_car_steps_per_s']:>9.0f}, {r['ms_per_step_sim']:.2f} ms/step sim, "
              f"{r['ms_per_step_ai']:.2f} ms/step AI, real-time x{r['real_time_factor']:.0f}")
    big = sims[16]
    out = {
        "bench": "sim_throughput",
        "track": "maggiore",
        "threads": 1,
        "car_steps_per_s_1x20": round(sims[1]["sim_plus_ai_car_steps_per_s"]),
        "car_steps_per_s_16x20": round(big["sim_plus_ai_car_steps_per_s"]),
        "sim_only_car_steps_per_s_16x20": round(big["sim_car_steps_per_s"]),
        "real_time_factor_16x20": round(big["real_time_factor"], 1),
        **{f"sim_only_car_steps_per_s_{n}x20": round(sims[n]["sim_car_steps_per_s"]) for n in (1, 16, 64)},
        **{f"ms_per_step_ai_{n}x20": round(sims[n]["ms_per_step_ai"], 3) for n in (1, 16, 64)},
        "goal_sim_16x20": GOAL_SIM,
        "goal_met": big["sim_car_steps_per_s"] >= GOAL_SIM,
        "env_car_steps_per_s_16x20": round(e["env_car_steps_per_s"]),
        "env_ms_per_step_16x20": {k.removeprefix("ms_per_step_"): round(v, 2) for k, v in e.items() if k.startswith("ms_per_step_")},
        "goal_env_16x20": GOAL_ENV,
        "env_goal_met": e["env_car_steps_per_s"] >= GOAL_ENV,
        **latency,
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
