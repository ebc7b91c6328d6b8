"""The rollout worker on its own: a scripted policy, its N-step windows and its eval reports."""

import numpy as np
import pytest

from sophy.agent.config import QRSACConfig
from sophy.env.config import EnvConfig
from sophy.env.rewards import RewardConfig
from sophy.rollout.worker import RolloutWorker
from sophy.scenarios.spec import ScenarioMix
from sophy.scenarios.tasks import EVAL, TRAIN, Task
from sophy.sim.car import get_car
from sophy.sim.track_io import get_track

ACTION = np.array([0.02, 0.6], np.float32)  # a little left, part throttle


def scripted_worker(n_step=3, gamma=0.9, stuck_reset_s=0.0):
    mix = ScenarioMix.from_dict({"name": "tt", "scenarios": [{"name": "time_trial", "share": 1.0}]})
    env = EnvConfig()
    env.features.n_course_points, env.features.max_nearby = 10, 2
    algo = QRSACConfig(hidden=[16, 16], n_step=n_step, gamma=gamma)
    worker = RolloutWorker(0, get_track("oval"), get_car("gt3"), RewardConfig(), env, mix, None, algo,
                           n_worlds=1, n_cars=1, stuck_reset_s=stuck_reset_s, seed=3)
    worker.policy.act = lambda obs, explore: np.tile(ACTION, (len(obs), 1))
    worker.policy.frozen_copy = lambda: worker.policy  # evals drive the same script
    rewards = []
    step = worker.race.step

    def recording_step(actions):
        out = step(actions)
        rewards.append(float(out.reward[0]))
        return out

    worker.race.step = recording_step
    return worker, rewards


def test_a_scripted_policy_yields_exact_n_step_windows():
    n_step, gamma, steps = 3, 0.9, 20
    worker, rewards = scripted_worker(n_step, gamma)
    chunk = worker.collect(steps, lambda wid: Task(TRAIN, "time_trial", 5, 1e3))
    assert set(chunk.transitions) == {"time_trial"}
    batch = chunk.transitions["time_trial"]
    # One window per step once N steps are held, none cut short (no termination, no time-out).
    assert len(batch) == steps - n_step + 1 == len(rewards) - n_step + 1
    np.testing.assert_allclose(batch.action, np.tile(ACTION, (len(batch), 1)))
    np.testing.assert_allclose(batch.discount, gamma**n_step)
    assert not batch.done.any()
    # Each window's reward is the discounted sum of the N step rewards it covers ...
    expected = [sum(gamma**i * rewards[t + i] for i in range(n_step)) for t in range(len(batch))]
    np.testing.assert_allclose(batch.reward[:, 0], expected, rtol=1e-5, atol=1e-6)
    # ... and its next observation is the first observation of the window N steps later.
    np.testing.assert_allclose(batch.next_obs[:-n_step], batch.obs[n_step:], rtol=1e-6)
    assert chunk.car_steps == steps


def test_an_eval_task_reports_its_laps_and_distance_and_records_nothing():
    worker, _ = scripted_worker(stuck_reset_s=5.0)  # an eval ends early only if the car is stuck 5 s
    reports = []
    for _ in range(3):  # a 6 s eval: 60 steps
        chunk = worker.collect(25, lambda wid: Task(EVAL, "", 9, 6.0))
        assert chunk.transitions == {}
        reports += chunk.reports
    ev = [r for r in reports if r.kind == EVAL]
    assert ev, reports
    m = ev[0].metrics
    for key in ("laps", "best_lap_s", "clean_share", "off_course_s", "wall_s", "collisions", "distance_m"):
        assert key in m, key
    assert m["laps"] == 0.0 and np.isnan(m["best_lap_s"]) and m["clean_share"] == 0.0
    assert m["cars"] == 1.0 and m["collisions"] == 0.0
    # 6 s at part throttle from the launch speed covers real ground along the track.
    assert 30.0 < m["distance_m"] < 6.0 * 90.0
    assert ev[0].car_steps == pytest.approx(60, abs=1)


def test_the_worlds_of_one_eval_merge_into_one_report():
    from sophy.rollout.worker import merge_eval_metrics

    a = {"laps": 2.0, "cars": 20.0, "clean_share": 0.1, "best_lap_s": 110.0, "mean_lap_s": 112.0,
         "invalid_laps": 5.0, "off_course_s": 1.0, "distance_m": 3000.0, "opponents": 0.0, "lost_control": 4.0}
    b = {"laps": 6.0, "cars": 20.0, "clean_share": 0.3, "best_lap_s": 108.0, "mean_lap_s": 109.0,
         "invalid_laps": 1.0, "off_course_s": 3.0, "distance_m": 5000.0, "opponents": 0.0, "lost_control": 2.0}
    none = {**b, "laps": 0.0, "cars": 10.0, "clean_share": 0.0, "best_lap_s": float("nan"), "mean_lap_s": float("nan")}
    m = merge_eval_metrics([a, b])
    # hand-worked: sums, the least best lap, lap-weighted mean lap, car-weighted per-car figures
    assert m == pytest.approx({"laps": 8.0, "cars": 40.0, "clean_share": 0.2, "best_lap_s": 108.0,
                               "mean_lap_s": (2 * 112 + 6 * 109) / 8, "invalid_laps": 6.0, "off_course_s": 2.0,
                               "distance_m": 4000.0, "opponents": 0.0, "lost_control": 6.0})
    m = merge_eval_metrics([a, none])
    assert m["best_lap_s"] == 110.0 and m["mean_lap_s"] == 112.0
    assert m["clean_share"] == pytest.approx(2.0 / 30) and m["cars"] == 30.0
    assert merge_eval_metrics([a]) == a


def test_an_eval_drives_the_weights_it_was_launched_with_to_its_end():
    from sophy.agent.qr_sac import QRSACLearner

    mix = ScenarioMix.from_dict({"name": "tt", "scenarios": [{"name": "time_trial", "share": 1.0}]})
    env = EnvConfig()
    env.features.n_course_points, env.features.max_nearby = 10, 2
    algo = QRSACConfig(hidden=[16, 16], policy_dropout=0.0)
    worker = RolloutWorker(0, get_track("oval"), get_car("gt3"), RewardConfig(), env, mix, None, algo,
                           n_worlds=2, n_cars=2, stuck_reset_s=0.0, seed=3)
    first, second = (QRSACLearner(worker.obs_dim, 2, QRSACConfig(hidden=[16, 16], policy_dropout=0.0, seed=k)).policy_weights()
                     for k in (1, 2))
    worker.set_weights(first, 500)
    tasks = iter([Task(EVAL, "", 9, 30.0), Task(TRAIN, "time_trial", 2, 1e3)])
    worker.collect(3, lambda wid: next(tasks))
    worker.set_weights(second, 1000)  # new weights mid-eval: the eval keeps its own
    frozen = worker.eval_policies[0]
    assert frozen.version == 500 and worker.version == 1000
    obs = worker.obs[:2].copy()
    executed = []
    step = worker.race.step
    worker.race.step = lambda actions: executed.append(np.array(actions, copy=True)) or step(actions)
    worker.collect(1, lambda wid: Task(TRAIN, "time_trial", 3, 1e3))
    np.testing.assert_allclose(executed[0][:2], frozen.act(obs, explore=False), rtol=1e-5, atol=1e-6)
    assert not np.allclose(executed[0][:2], worker.policy.act(obs, explore=False), atol=1e-4)
