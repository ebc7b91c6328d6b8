"""The teacher as a proposal: the critics' choice between the policy's action and the teacher's,
when acting, in the target and in a race, against slow references and critics built by hand."""

import numpy as np
import pytest
import torch

from sophy.agent import proposal
from sophy.agent.config import QRSACConfig
from sophy.agent.losses import critic_value, minimum_quantile
from sophy.agent.networks import QuantileCritics
from sophy.agent.policy import Policy
from sophy.agent.qr_sac import QRSACLearner
from sophy.core.batch import TransitionBatch
from sophy.core.errors import SophyInputError
from sophy.env.config import EnvConfig
from sophy.env.rewards import RewardConfig
from sophy.rollout.worker import RolloutWorker
from sophy.scenarios.hybrid import HybridDriver, Proposer
from sophy.scenarios.spec import ScenarioMix
from sophy.scenarios.tasks import EVAL, TRAIN, Task
from sophy.sim.car import get_car
from sophy.sim.track_io import get_track

OBS = 6


def steer_critics(critics: QuantileCritics, sign: float) -> QuantileCritics:
    """Critics whose every quantile is ``sign * (steer + 2) + quantile index / 10``: they rate
    a larger steer higher (sign +1) or lower (sign -1), whatever the state."""
    with torch.no_grad():
        for p in critics.parameters():
            p.zero_()
        critics.weights[0][:, OBS, 0] = 1.0  # the steer input to hidden unit 0
        critics.biases[0][:, :, 0] = 2.0  # steer + 2 > 0: through the ReLU unchanged
        critics.weights[1][:, 0, :] = sign
        critics.biases[1][:, :, :] = torch.arange(critics.n_quantiles, dtype=torch.float32) / 10
    return critics


def proposal_config(**kw) -> QRSACConfig:
    return QRSACConfig(**{"hidden": [4], "n_quantiles": 4, "critic_layer_norm": False, "teacher_role": "proposal",
                          "policy_dropout": 0.0, **kw})


def test_the_pessimistic_value_is_the_least_critics_lower_tail():
    q = torch.randn(2, 5, 8)
    torch.testing.assert_close(proposal.pessimistic_value(q, 1.0), critic_value(q)[:, 0])
    low = torch.stack([q[k].sort(dim=-1).values[:, :2].mean(dim=-1) for k in range(2)]).min(dim=0).values
    torch.testing.assert_close(proposal.pessimistic_value(q, 0.25), low)


def test_the_candidates_pass_matches_one_forward_per_candidate():
    critics = QuantileCritics(OBS, 2, [16, 16], 8, 2, layer_norm=True)
    obs, acts = torch.randn(5, OBS), torch.rand(3, 5, 2) * 2 - 1
    out = critics.candidates(obs, acts)
    for c in range(3):
        torch.testing.assert_close(out[:, c], critics(obs, acts[c]), rtol=1e-5, atol=1e-5)


def test_the_hard_choice_takes_the_highest_valid_candidate_and_the_margin_favours_the_teacher():
    values = torch.tensor([[1.0, 5.0, 2.0], [3.0, 4.0, 1.0], [0.0, 9.0, 1.5]])  # [C=3, B=3]
    valid = torch.tensor([[True, True, True], [True, True, True], [True, False, True]])
    # columns are rows: row 1's third candidate has none, so its 9 does not count
    assert proposal.choose(values, valid).tolist() == [1, 0, 0]
    assert proposal.choose(values, valid, margin=2.5).tolist() == [1, 1, 2]  # 4 + 2.5 > 5, 1.5 + 2.5 > 2
    tie = torch.tensor([[1.0], [1.0]])
    assert proposal.choose(tie, torch.ones(2, 1, dtype=torch.bool)).tolist() == [0]  # ties: the policy


def test_the_soft_choice_follows_the_softmax_scaled_to_the_gap():
    values = torch.tensor([[0.0] * 4000, [10.0] * 4000])  # a gap of 10 in every row
    picks = proposal.choose(values, torch.ones(2, 4000, dtype=torch.bool), temperature=1.0,
                            generator=torch.Generator().manual_seed(0))
    # T = 1 x the mean gap (10): P(teacher) = 1 / (1 + e^-1) = 0.731
    assert abs(float((picks == 1).float().mean()) - 1 / (1 + np.exp(-1.0))) < 0.03


@pytest.mark.parametrize("sign, expect", [(+1.0, "teacher"), (-1.0, "policy")])
def test_the_hybrid_acts_exactly_as_the_candidate_its_critics_rate_higher(sign, expect):
    policy = Policy(OBS, 2, proposal_config())
    steer_critics(policy.critics, sign)
    obs = np.random.default_rng(0).normal(size=(7, OBS)).astype(np.float32)
    mine = np.tile(np.float32([[-0.5, 0.3]]), (7, 1))
    teacher = np.tile(np.float32([[0.5, -0.2]]), (7, 1))[:, None, :]
    action, index = policy.choose(obs, mine, teacher)
    np.testing.assert_array_equal(action, teacher[:, 0] if expect == "teacher" else mine)
    assert (index == (1 if expect == "teacher" else 0)).all()
    teacher[2] = np.nan  # no proposal for that car: the policy's action
    action, index = policy.choose(obs, mine, teacher)
    np.testing.assert_array_equal(action[2], mine[2])


def test_the_target_bootstraps_from_the_better_of_the_policys_and_the_teachers_action():
    cfg = proposal_config(alpha=0.1, auto_alpha=False)
    learner = QRSACLearner(OBS, 2, cfg)
    steer_critics(learner.target_critics, +1.0)  # the larger steer is better
    rng = np.random.default_rng(1)
    b = 64
    next_obs = torch.as_tensor(rng.normal(size=(b, OBS)).astype(np.float32))
    with torch.no_grad():
        next_action, next_log_prob = learner.policy.sample(next_obs)
    teacher = rng.uniform(-1, 1, (b, 1, 2)).astype(np.float32)
    teacher[:8] = np.nan  # rows without a proposal bootstrap from the policy
    reward, done = torch.full((b, 1), 0.5), torch.zeros(b, 1)
    done[3] = 1.0
    with torch.no_grad():
        target = learner._proposal_target(next_obs, next_action, next_log_prob, teacher, reward, done, 0.9, cfg.alpha, None)
    for i in range(b):  # the slow reference: one row at a time, by the rule
        with torch.no_grad():
            check_row(learner, cfg, next_obs, next_action, next_log_prob, teacher, done, target, i)
    took_teacher = (teacher[8:, 0, 0] > next_action[8:, 0].numpy())
    assert learner.target_rl == int((~took_teacher).sum()) and learner.target_proposed == b - 8


def check_row(learner, cfg, next_obs, next_action, next_log_prob, teacher, done, target, i):
    if True:
        a_pi, a_t = next_action[i:i + 1], torch.as_tensor(teacher[i])
        z_pi = learner.target_critics(next_obs[i:i + 1], a_pi)
        if np.isnan(teacher[i]).any() or float(critic_value(z_pi)) >= float(critic_value(learner.target_critics(next_obs[i:i + 1], a_t))):
            z, bonus = minimum_quantile(z_pi), cfg.alpha * next_log_prob[i]
        else:
            z, bonus = minimum_quantile(learner.target_critics(next_obs[i:i + 1], a_t)), 0.0
        expected = 0.5 + 0.9 * (1 - float(done[i])) * (z - bonus)
        torch.testing.assert_close(target[i:i + 1], expected, rtol=1e-5, atol=1e-5)


def _batch(rng, b=32, proposals=True):
    return TransitionBatch(rng.normal(size=(b, OBS)).astype(np.float32), rng.uniform(-1, 1, (b, 2)).astype(np.float32),
                           rng.normal(size=(b, 1)).astype(np.float32), rng.normal(size=(b, OBS)).astype(np.float32),
                           np.zeros((b, 1), np.float32), np.full((b, 1), 0.97, np.float32),
                           next_proposals=rng.uniform(-1, 1, (b, 1, 2)).astype(np.float32) if proposals else None)


def test_the_update_logs_the_target_share_and_a_resume_keeps_its_counters(tmp_path):
    learner = QRSACLearner(OBS, 2, proposal_config(hidden=[16], batch_size=32))
    rng = np.random.default_rng(2)
    for _ in range(3):
        m = learner.update(_batch(rng))
    assert 0.0 <= m["target_rl_share"] <= 1.0 and m["target_proposed_rows"] == 1.0
    assert "loss_teacher" not in m and "teacher_weight" not in m  # the actor's loss is the RL loss alone
    assert learner.target_proposed == 96
    learner.save(tmp_path / "c.pt")
    back = QRSACLearner.restore(tmp_path / "c.pt")
    assert (back.updates, back.target_proposed, back.target_rl) == (3, 96, learner.target_rl)
    # the same next update from the restored state: the counters and the networks carry on alike
    batch = _batch(np.random.default_rng(9))
    rng_state = torch.get_rng_state()  # the restore set torch's generator to the saved state
    a = learner.update(batch)
    torch.set_rng_state(rng_state)
    b = back.update(batch)
    assert a["loss_critic"] == pytest.approx(b["loss_critic"], rel=1e-6)
    assert back.target_rl == learner.target_rl


def test_the_acting_weights_carry_the_critics_and_a_plain_policy_ignores_them():
    learner = QRSACLearner(OBS, 2, proposal_config(hidden=[16]))
    weights = learner.policy_weights()
    hybrid = Policy(OBS, 2, learner.config)
    hybrid.load_weights(weights)
    for k, v in learner.critics.state_dict().items():
        torch.testing.assert_close(hybrid.critics.state_dict()[k], v)
    plain = Policy(OBS, 2, QRSACConfig(hidden=[16]))
    plain.load_weights(weights)  # an opponent snapshot of a proposal run drives as its actor
    assert plain.critics is None


def test_a_bad_proposal_setting_is_an_input_error():
    for bad in ({"teacher_role": "teach"}, {"proposal_quantiles": 0.0}, {"proposal_paces": []},
                {"proposal_margin": -1.0}, {"proposal_temperature": -0.1}):
        with pytest.raises(SophyInputError):
            QRSACConfig(**bad)


def proposal_worker(n_worlds=1, n_cars=2, n_step=2, **algo):
    mix = ScenarioMix.from_dict({"name": "tt", "scenarios": [{"name": "time_trial", "share": 1.0}]})
    env = EnvConfig()
    env.features.n_course_points, env.features.max_nearby = 10, 2
    cfg = QRSACConfig(hidden=[16, 16], n_step=n_step, teacher_role="proposal", policy_dropout=0.0, **algo)
    return RolloutWorker(0, get_track("oval"), get_car("gt3"), RewardConfig(), env, mix, None, cfg,
                         n_worlds=n_worlds, n_cars=n_cars, stuck_reset_s=0.0, teacher_pace=0.9, seed=5)


def test_a_rollout_stores_the_teachers_action_at_each_windows_next_state():
    worker = proposal_worker()
    task = lambda wid: Task(TRAIN, "time_trial", 7, 1e3)  # noqa: E731
    worker.collect(3, task)
    chunk = worker.collect(1, task)
    (batch,) = chunk.transitions.values()
    assert batch.teacher_action is None  # no imitation: no labels
    # the candidates at next_obs are the teacher's in the state the cars reached
    expected = Proposer(worker.world, worker.ref, 0.9).actions(np.arange(worker.world.n))
    np.testing.assert_allclose(batch.next_proposals, expected, rtol=1e-6)
    assert chunk.timers["rollout_teacher"] > 0


def test_critics_that_rate_the_teacher_higher_make_the_rollout_drive_the_teacher():
    import copy

    worker = proposal_worker(proposal_margin=1.0, n_step=1)
    with torch.no_grad():  # critics with one value for every action: the margin gives the teacher each tie
        for p in worker.policy.critics.parameters():
            p.zero_()
    task = lambda wid: Task(TRAIN, "time_trial", 7, 1e3)  # noqa: E731
    worker.collect(3, task)
    before = copy.deepcopy(worker.world)
    chunk = worker.collect(1, task)
    (batch,) = chunk.transitions.values()
    expected = Proposer(before, worker.ref, 0.9).actions(np.arange(before.n))[:, 0]
    np.testing.assert_allclose(batch.action, expected, rtol=1e-6)  # the executed action is the teacher's
    assert worker._report(0).metrics["acting_rl_share"] == 0.0  # the training task's share of RL actions


def test_an_eval_reports_the_hybrid_and_the_actor_alone_with_the_rl_share():
    worker = proposal_worker(n_cars=4)
    tasks = iter([Task(EVAL, "", 1, 3.0)] + [Task(TRAIN, "time_trial", 2, 1e3)] * 5)
    chunk = worker.collect(40, lambda wid: next(tasks))
    (report,) = [r for r in chunk.reports if r.kind == EVAL]
    m = report.metrics
    assert m["cars"] == 2 and m["actor_cars"] == 2  # every other car drives as the actor alone
    assert 0.0 <= m["rl_share"] <= 1.0
    assert {"actor_clean_share", "actor_best_lap_s", "actor_off_course_s"} <= set(m)


def test_a_hybrid_driver_with_teacher_rating_critics_races_as_the_teacher(tracks):
    from sophy.env.features import FeatureConfig, FeatureSpec
    from sophy.race.run import Entry, run_race

    track, car = tracks["oval"], get_car("gt3")
    features = FeatureConfig(n_course_points=10, max_nearby=2)
    cfg = QRSACConfig(hidden=[16, 16], teacher_role="proposal", policy_dropout=0.0, proposal_margin=1.0)
    policy = Policy(FeatureSpec.default(features).size, 2, cfg)
    with torch.no_grad():  # one value for every action: the margin gives the teacher each tie
        for p in policy.critics.parameters():
            p.zero_()
    driver = HybridDriver(policy, teacher_pace=0.9, track_name="oval")
    hybrid = run_race(track, car, [Entry("hybrid", driver)], laps=1, features=features, seed=3, time_limit_s=20.0)
    assert driver.chosen > 0 and driver.rl_share == 0.0
    actor = HybridDriver(policy, teacher_pace=0.9, track_name="oval", actor_only=True)
    alone = run_race(track, car, [Entry("actor", actor)], laps=1, features=features, seed=3, time_limit_s=20.0)
    assert actor.chosen == 0
    # the hybrid drove the teacher's lap: far beyond where the untrained actor got
    assert hybrid.cars["distance_driven_m"][0] > alone.cars["distance_driven_m"][0] + 100


def test_a_fresh_residual_drives_the_teacher_exactly_and_any_residual_stays_within_its_bound(tracks):
    from sophy.env.features import FeatureConfig, FeatureSpec
    from sophy.sim.world import World

    features = FeatureConfig(n_course_points=10, max_nearby=2)
    dim = FeatureSpec.default(features).size
    learner = QRSACLearner(dim, 2, QRSACConfig(hidden=[16, 16], teacher_role="residual", residual_scale=0.15))
    policy = Policy(dim, 2, learner.config)
    policy.load_weights(learner.policy_weights())
    driver = HybridDriver(policy, teacher_pace=0.9, track_name="oval")
    world = World(tracks["oval"], get_car("gt3"), 1, 4)
    world.reset(np.ones((1, 4), bool), s=np.array([[10.0, 80.0, 300.0, 900.0]]), lateral=np.zeros((1, 4)),
                speed=np.full((1, 4), 30.0), heading_offset=0.0)
    driver.bind(world)
    cars = np.arange(4)
    obs = np.random.default_rng(0).normal(size=(4, dim)).astype(np.float32)
    teacher = Proposer(world, driver.proposer.teachers[0].ref, 0.9).actions(cars)[:, 0]
    np.testing.assert_allclose(driver.act(obs, cars=cars), teacher, atol=1e-6)  # its mean starts at 0
    with torch.no_grad():  # any residual: at most residual_scale from the teacher, inside [-1, 1]
        for p in policy.net.parameters():
            p.normal_(0.0, 1.0)
    moved = driver.act(obs, cars=cars)
    assert np.all(np.abs(moved - teacher) <= 0.15 + 1e-6) and np.all(np.abs(moved) <= 1.0)
    assert not np.allclose(moved, teacher)


def test_the_residual_target_and_policy_loss_judge_the_executed_action():
    cfg = QRSACConfig(hidden=[16], n_quantiles=4, teacher_role="residual", residual_scale=0.2, alpha=0.0,
                      auto_alpha=False, residual_critic_only_updates=2, batch_size=16)
    learner = QRSACLearner(OBS, 2, cfg)
    rng = np.random.default_rng(4)
    batch = _batch(rng, b=16)
    batch = batch.with_fields(teacher_action=rng.uniform(-1, 1, (16, 2)).astype(np.float32))
    before = {k: v.clone() for k, v in learner.policy.state_dict().items()}
    m = learner.update(batch)
    assert m["residual_critic_only"] == 1.0  # the critics learn alone first: the policy is untouched
    for k, v in learner.policy.state_dict().items():
        torch.testing.assert_close(v, before[k])
    learner.update(batch)
    m = learner.update(batch)
    assert "residual_critic_only" not in m and m["policy_grad_norm"] > 0
    # the target's next action is the teacher's at s' plus the bounded residual
    torch.manual_seed(0)
    next_obs = torch.as_tensor(batch.next_obs)
    sample, _ = learner.policy.sample(next_obs)
    composed = proposal.residual_action(torch.as_tensor(batch.next_proposals[:, 0]), sample, 0.2)
    assert torch.all((composed - torch.as_tensor(batch.next_proposals[:, 0])).abs() <= 0.2 + 1e-6)


def test_a_hybrid_drives_the_pettingzoo_and_gymnasium_envs_as_it_races():
    import gymnasium as gym

    from sophy.env.pettingzoo_env import RaceParallelEnv
    from sophy.scenarios.hybrid import act_in_env

    env = RaceParallelEnv(track="oval", n_agents=2, n_opponents=0, seed=1)
    obs, _ = env.reset(seed=1)
    cfg = QRSACConfig(hidden=[16, 16], teacher_role="proposal", policy_dropout=0.0, proposal_margin=1.0)
    policy = Policy(env.race.obs_dim, 2, cfg)
    with torch.no_grad():  # one value for every action: the margin gives the teacher each tie
        for p in policy.critics.parameters():
            p.zero_()
    driver = HybridDriver(policy, teacher_pace=0.9, track_name="oval")
    actions = act_in_env(driver, env, obs)
    teacher = Proposer(env.race.world, env.ref, 0.9).actions(np.arange(2))[:, 0]
    np.testing.assert_allclose(np.stack([actions["car_0"], actions["car_1"]]), teacher, atol=1e-6)
    single = gym.make("sophy/Race-v0", track="oval")
    o, _ = single.reset(seed=2)
    a = act_in_env(driver, single, o)
    base = single.unwrapped
    expected = Proposer(base.race.world, base.ref, 0.9).actions(base.race.agent_cars[:1])[0, 0]
    np.testing.assert_allclose(a, expected, atol=1e-6)


def test_a_proposal_checkpoint_races_as_its_hybrid_and_as_its_actor_alone(tmp_path, monkeypatch):
    from sophy.cli.main import main
    from sophy.env.features import FeatureConfig, FeatureSpec
    from sophy.race.run import load_racer

    monkeypatch.setenv("SOPHY_RUNS_DIR", str(tmp_path / "runs"))
    features = {"n_course_points": 10, "max_nearby": 2}
    dim = FeatureSpec.default(FeatureConfig(**features)).size
    learner = QRSACLearner(dim, 2, QRSACConfig(hidden=[16, 16], teacher_role="proposal", policy_dropout=0.0))
    path = learner.save(tmp_path / "run" / "checkpoint.pt", extra={
        "config": {"env": {"features": features}}, "track": "oval", "car": "gt3", "teacher_pace": 0.9})
    driver, _ = load_racer(str(path))
    assert isinstance(driver, HybridDriver) and driver.teacher_pace == 0.9 and not driver.actor_only
    for name, p in driver.policy.critics.state_dict().items():  # the run's critics choose
        torch.testing.assert_close(p, learner.critics.state_dict()[name])
    actor, _ = load_racer(str(path), actor_only=True)
    assert actor.actor_only
    assert main(["race", "--track", "oval", str(path), "ai", "--laps", "1", "--no-video"]) == 0
    assert main(["race", "--track", "oval", str(path), "--actor-only", "--laps", "1", "--no-video"]) == 0
    assert len(list((tmp_path / "runs" / "race").glob("*/results.csv"))) >= 1
