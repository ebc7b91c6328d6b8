"""The compiled features and reward components (``env/kernels.py``) against their slow numpy
references (``tests/reference_env.py``), on both simulator paths.

Tolerances: standardised features within 2e-5 (the reference builds course points from float32
matrices, whose world-to-car offsets round to ~1e-4 m; here they are float64); raw features
within 2e-4 m; the reward components within 1e-9 (sums in another order)."""

import numpy as np
import pytest
from reference_env import features_raw, reward_components

from sophy.env.batched_race import BatchedRace
from sophy.env.features import FeatureConfig
from sophy.env.rewards import KERNEL_COMPONENTS, RaceSnapshot, load_reward
from sophy.sim.car import get_car
from sophy.sim.ai import BuiltinAI


class _Idle:
    def __init__(self, shape):
        self.zeros = np.zeros(shape)

    def actions(self):
        return self.zeros


def _race(track, features=None):
    race = BatchedRace(track, get_car(track.default_car), 3, 20, np.ones((3, 20), bool),
                       load_reward(track.default_reward), features=features, opponents=_Idle((3, 20, 2)),
                       seed=0)
    i = np.arange(20)
    race.reset(np.ones((3, 20), bool), np.tile(-7.0 * i, (3, 1)), np.tile(np.where(i % 2, 1.7, -1.7), (3, 1)),
               np.tile(np.linspace(40, 25, 20), (3, 1)))
    return race


@pytest.mark.parametrize("name", ["maggiore", "seaside", "sarthe"])
@pytest.mark.parametrize("features", [None, FeatureConfig(n_course_points=20, max_nearby=2)])
def test_features_and_rewards_match_their_references(tracks, name, features):
    race = _race(tracks[name], features)
    f, rc, cars = race.features, race.rewards, race.agent_cars
    ai, rng = BuiltinAI(race.world, seed=0), np.random.default_rng(0)
    # The built-in AI with steering noise, and every third car on smoothed random actions: the
    # AI alone avoids the others, and each component must fire to be compared.
    wild = np.arange(20) % 3 == 0
    noise = np.zeros((3, 20, 2))
    nonzero = dict.fromkeys(KERNEL_COMPONENTS, 0)
    for _ in range(40):
        before = RaceSnapshot.take(race.world)
        noise = 0.7 * noise + 0.3 * rng.uniform(-1.0, 1.0, noise.shape)
        actions = ai.actions() + rng.normal(0, 0.3, (3, 20, 2))
        actions[:, wild] = noise[:, wild] + np.array([0.0, 0.6])
        race.world.step(np.clip(actions, -1, 1))
        ref = features_raw(f, cars)
        np.testing.assert_allclose(f.raw(cars), ref, rtol=0, atol=2e-4)
        z_ref = np.clip((ref - f._mean) * f._inv_std, -5, 5)
        np.testing.assert_allclose(f(cars), z_ref, rtol=0, atol=2e-5)
        fast, slow = rc.components(before, cars), reward_components(rc, before, cars)
        for k in nonzero:
            np.testing.assert_allclose(fast[k], slow[k], rtol=0, atol=1e-9, err_msg=k)
            nonzero[k] += int(np.count_nonzero(slow[k]))
    assert all(nonzero.values()), nonzero  # every component fired, so each was compared


def test_features_into_a_given_buffer(tracks):
    race = _race(tracks["oval"])
    f, cars = race.features, race.agent_cars
    out = np.full((len(cars), f.size), np.nan, np.float32)
    assert f(cars, out=out) is out
    np.testing.assert_array_equal(out, f(cars))


def test_one_car_worlds_have_no_pair_components(tracks):
    track = tracks["oval"]
    race = BatchedRace(track, get_car("gt3"), 2, 1, np.ones((2, 1), bool), load_reward("maggiore"),
                       opponents=_Idle((2, 1, 2)), seed=0)
    race.reset(np.ones((2, 1), bool), np.array([[0.0], [50.0]]), speed=30.0)
    before = RaceSnapshot.take(race.world)
    race.world.step(np.tile([0.0, 1.0], (2, 1, 1)))
    fast, slow = race.rewards.components(before, race.agent_cars), reward_components(race.rewards, before, race.agent_cars)
    for k in KERNEL_COMPONENTS:
        np.testing.assert_allclose(fast[k], slow[k], rtol=0, atol=1e-9, err_msg=k)
    assert fast["progress"].min() > 2.0 and not fast["collision"].any()


PLAIN_PYTHON_RUN = """
import numpy as np
from sophy.env.batched_race import BatchedRace
from sophy.env.features import FeatureConfig
from sophy.env.rewards import load_reward
from sophy.sim.car import get_car
from sophy.sim.track_io import get_track
race = BatchedRace(get_track("oval"), get_car("gt3"), 1, 3, np.ones((1, 3), bool), load_reward("maggiore"),
                   features=FeatureConfig(n_course_points=10, max_nearby=2), seed=0)
race.reset(np.ones((1, 3), bool), np.array([[0.0, 9.0, 18.0]]), np.array([[1.5, -1.5, 0.0]]), speed=25.0)
rows = []
for t in range(3):
    step = race.step(np.tile([0.05 * t, 0.8], (3, 1)))
    rows.append(np.concatenate([step.obs.ravel(), step.reward]))
np.save(__import__("sys").argv[1], np.array(rows))
"""


def test_the_kernels_run_as_plain_python(tmp_path):
    # NUMBA_DISABLE_JIT=1 runs every kernel (simulator and env) uncompiled, for a debugger; a
    # short race gives the compiled run's observations and rewards.
    import os
    import subprocess
    import sys

    out = {}
    for flag in ("1", "0"):
        path = tmp_path / f"run_{flag}.npy"
        env = {**os.environ, "NUMBA_DISABLE_JIT": flag}
        proc = subprocess.run([sys.executable, "-c", PLAIN_PYTHON_RUN, str(path)], env=env, capture_output=True,
                              text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr[-2000:]
        out[flag] = np.load(path)
    assert np.abs(out["0"]).max() > 0
    np.testing.assert_allclose(out["1"], out["0"], rtol=0, atol=1e-5)
