"""The PettingZoo ParallelEnv passes PettingZoo's own API test and races its agents together."""

import numpy as np
import pytest

pettingzoo = pytest.importorskip("pettingzoo")

from pettingzoo.test import parallel_api_test  # noqa: E402

from sophy.env.pettingzoo_env import RaceParallelEnv  # noqa: E402


def test_parallel_api_test_passes():
    parallel_api_test(RaceParallelEnv(track="oval", n_agents=3, n_opponents=2, time_limit_s=5.0, seed=0), num_cycles=60)


def test_agents_race_together_and_truncate_at_the_time_limit():
    env = RaceParallelEnv(track="oval", n_agents=2, n_opponents=2, time_limit_s=3.0, seed=1)
    obs, infos = env.reset(seed=1)
    assert set(obs) == {"car_0", "car_1"} and obs["car_0"].shape == env.observation_space("car_0").shape
    steps, progress = 0, 0.0
    while env.agents:
        obs, rewards, terms, truncs, infos = env.step({a: np.array([0.0, 0.5], np.float32) for a in env.agents})
        steps += 1
        progress += infos["car_0"]["reward_components"]["progress"]
        assert not any(terms.values())
        assert set(infos["car_0"]["reward_components"]) >= {"progress", "collision", "unsporting"}
    assert steps == 30 and all(truncs.values())
    assert progress > 20.0  # half throttle from a flying start: it drove on


def test_the_documented_example_runs():
    """docs/internals.md's random-policy loop, as printed there (a whole 150 s race)."""
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "docs" / "internals.md").read_text()
    block = next(b for b in readme.split("```python")[1:] if "from sophy.env import RaceParallelEnv" in b)
    code = "\n".join(line[2:] if line.startswith("  ") else line for line in block.split("```")[0].splitlines())
    scope: dict = {}
    exec(compile(code, "docs/internals.md", "exec"), scope)  # noqa: S102
    env = scope["env"]
    assert env.agents == [] and len(scope["rewards"]) == 4 and all(scope["truncations"].values())
