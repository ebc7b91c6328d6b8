"""gymnasium sophy/Race-v0, the batched multi-car interface and the delays."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sophy  # noqa: F401  (registers sophy/Race-v0)
from sophy.core.errors import SophyInputError
from sophy.env.batched_race import BatchedRace
from sophy.env.delay import ActionDelay, DelayConfig
from sophy.env.rewards import COMPONENTS, load_reward
from sophy.sim.car import get_car
from sophy.sim.ai import PIDDriver


def test_registered_and_spaces():
    env = gymnasium.make("sophy/Race-v0", track="sarthe")
    assert env.observation_space.shape == (626,) and env.observation_space.dtype == np.float32
    assert env.action_space.shape == (2,)
    np.testing.assert_array_equal(env.action_space.low, [-1, -1])
    assert env.unwrapped.car.name == "x2019" and env.unwrapped.reward_config.name == "sarthe"


@pytest.mark.parametrize("kwargs", [
    dict(track="oval"),
    dict(track="maggiore", scenario="race", n_opponents=3, render_mode="rgb_array"),
    dict(track="oval", delay_ms=150.0, jitter_prob=0.2),
])
def test_check_env_passes(kwargs):
    check_env(gymnasium.make("sophy/Race-v0", **kwargs).unwrapped, skip_render_check=False)


def test_random_policy_1500_steps_no_nan_and_truncation_at_150_s():
    env = gymnasium.make("sophy/Race-v0", track="maggiore", scenario="race", n_opponents=2, disable_env_checker=True)
    env.action_space.seed(0)
    obs, info = env.reset(seed=0)
    for t in range(1, 1501):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert np.isfinite(obs).all() and np.isfinite(reward)
        assert all(np.isfinite(v) for v in info["reward_components"].values())
        assert not terminated
        assert truncated == (t == 1500)
    assert set(info["reward_components"]) == set(COMPONENTS)
    for key in ("lap_completed", "last_lap_time", "off_course", "wall_contact", "car_contact"):
        assert key in info


def test_render_gives_a_top_down_frame():
    env = gymnasium.make("sophy/Race-v0", track="oval", render_mode="rgb_array")
    env.reset(seed=1)
    frame = env.render()
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8
    assert (frame == [220, 30, 30]).all(axis=2).sum() > 0  # the agent is drawn


def test_bad_kwargs_are_input_errors():
    with pytest.raises(SophyInputError, match="unknown scenario"):
        gymnasium.make("sophy/Race-v0", scenario="drift")
    with pytest.raises(SophyInputError, match="0..250"):
        gymnasium.make("sophy/Race-v0", delay_ms=400)


def test_each_reset_draws_new_randomness():
    env = gymnasium.make("sophy/Race-v0", track="oval")
    a, _ = env.reset(seed=3)
    b, _ = env.reset()
    c, _ = env.reset(seed=3)
    assert not np.array_equal(a, b)
    np.testing.assert_array_equal(a, c)


def test_batched_interface_agents_only_and_masked_resets(tracks):
    track = tracks["oval"]
    agents = np.array([[True, False, True, False], [False, True, False, False]])
    race = BatchedRace(track, get_car("gt3"), 2, 4, agents, load_reward("maggiore"), seed=0)
    s = np.array([[0.0, 100.0, 30.0, 150.0], [300.0, 200.0, 400.0, 450.0]])  # opponents ahead
    obs = race.reset(np.ones((2, 4), bool), s, speed=20.0)
    assert obs.shape == (3, race.obs_dim)
    np.testing.assert_array_equal(race.agent_cars, [0, 2, 5])
    out = race.step(np.tile([0.0, 0.5], (3, 1)))
    assert out.obs.shape == (3, race.obs_dim) and out.reward.shape == (3,)
    assert all(v.shape == (3,) for v in out.components.values())
    dist = race.world.distance_m.copy()
    # a masked reset relaunches world 1 only, and restarts only its clock
    race.reset(np.array([[False] * 4, [True] * 4]), s, speed=0.0)
    np.testing.assert_array_equal(race.world.distance_m[:4], dist[:4])
    np.testing.assert_allclose(race.world.distance_m[4:], s[1])
    np.testing.assert_allclose(race.world_time, [0.1, 0.0])
    # opponents are driven by the opponent driver, not the agent actions
    race.opponents = PIDDriver(race.world, offset_m=0.0, speed_mps=15.0)
    others = np.setdiff1d(np.arange(8), race.agent_cars)
    for _ in range(30):
        race.step(np.tile([0.0, -1.0], (3, 1)))  # agents brake
        np.testing.assert_array_equal(race.world.last_actions[race.agent_cars], np.tile([0.0, -1.0], (3, 1)))
    assert np.all(race.world.last_actions[others, 1] > -1.0)  # holding 15 m/s, not braking
    assert np.all(race.world.speed()[others] > 10.0)


def test_action_delay_queue_frames():
    d = ActionDelay(1, DelayConfig(perception_ms=100.0, action_ms=1000 / 30))  # 6 + 2 frames
    assert DelayConfig(perception_ms=100.0, action_ms=1000 / 30).frames == 8
    outs = [d.push(np.array([[k, k]], float)) for k in (1.0, 2.0, 3.0)]
    held, current, hold, _ = outs[2]
    assert hold[0] == 2 and held[0, 0] == 1.0 and current[0, 0] == 2.0
    assert outs[0][1][0, 0] == 0.0  # nothing has arrived yet: the car coasts


def test_delay_of_one_step_shifts_the_trajectory(tracks):
    def run(delay_ms):
        race = BatchedRace(tracks["oval"], get_car("gt3"), 1, 1, np.ones((1, 1), bool), load_reward("maggiore"),
                           delay=DelayConfig(perception_ms=delay_ms))
        race.opponents = PIDDriver(race.world)
        race.reset(np.ones((1, 1), bool), 10.0, speed=10.0)
        xs = []
        for k in range(12):
            race.step(np.array([[0.3 if k >= 2 else 0.0, 0.5]]))
            xs.append(race.world.state.yaw[0])
        return np.array(xs)

    on_time, late = run(0.0), run(100.0)
    assert on_time[2] != on_time[1]  # the steer starts acting at step 2...
    np.testing.assert_allclose(late[2], late[1], atol=1e-9)  # ...one step later with 100 ms
    assert abs(late[3] - late[2]) > 1e-4


def test_jitter_flags_delayed_steps(tracks):
    race = BatchedRace(tracks["oval"], get_car("gt3"), 1, 1, np.ones((1, 1), bool), load_reward("maggiore"),
                       delay=DelayConfig(jitter_prob=0.5, jitter_max_ms=50.0), seed=3)
    race.opponents = PIDDriver(race.world)
    race.reset(np.ones((1, 1), bool), 10.0, speed=10.0)
    flags = [bool(race.step(np.array([[0.0, 0.5]])).info["delayed"][0]) for _ in range(40)]
    assert 5 < sum(flags) < 35
