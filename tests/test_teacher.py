"""The teacher: its labels on the students' own states, where they go and where they never go,
the imitation term they feed, and its pace."""

import copy

import numpy as np
import pytest
import torch

from sophy.agent.config import QRSACConfig
from sophy.agent.qr_sac import QRSACLearner
from sophy.core.batch import TransitionBatch
from sophy.env.config import EnvConfig
from sophy.env.rewards import RewardConfig
from sophy.replay.nstep import NStepWriter
from sophy.replay.table import ReplayTable
from sophy.rollout.worker import RolloutWorker
from sophy.scenarios.spec import ScenarioMix
from sophy.scenarios.tasks import EVAL, TRAIN, Task
from sophy.scenarios.teacher import fastest_clean_pace
from sophy.sim.car import get_car
from sophy.sim.ai import BuiltinAI
from sophy.sim.track_io import get_track


def teaching_worker(n_worlds=1, n_step=1, pace=0.9, scenario=None, n_cars=1, clear_m=0.0):
    mix = ScenarioMix.from_dict({"name": "tt", "scenarios": [scenario or {"name": "time_trial", "share": 1.0}]})
    env = EnvConfig()
    env.features.n_course_points, env.features.max_nearby = 10, 2
    algo = QRSACConfig(hidden=[16, 16], n_step=n_step, teacher_weight=1.0)
    return RolloutWorker(0, get_track("oval"), get_car("gt3"), RewardConfig(), env, mix, None, algo,
                         n_worlds=n_worlds, n_cars=n_cars, stuck_reset_s=0.0, teacher_pace=pace,
                         teacher_clear_m=clear_m, seed=5)


def test_the_label_is_the_ais_action_in_the_cars_own_state():
    worker = teaching_worker()
    task = lambda wid: Task(TRAIN, "time_trial", 7, 1e3)  # noqa: E731
    worker.collect(3, task)  # the student drives off somewhere of its own
    before = copy.deepcopy(worker.world)
    chunk = worker.collect(1, task)
    (batch,) = chunk.transitions.values()
    expected = BuiltinAI(before, pace=0.9, skill_std=0.0, line_std_m=0.0, ref=worker.ref).actions().reshape(-1, 2)
    np.testing.assert_allclose(batch.teacher_action, expected, rtol=1e-6)
    assert not np.allclose(batch.teacher_action, batch.action)  # the student's action is its own


def test_a_car_left_of_the_line_is_taught_to_steer_back_right():
    worker = teaching_worker()
    world = worker.world
    ref = worker.ref
    s = 50.0
    idx = int(s / worker.track.ds_m)
    world.reset(np.ones((1, 1), bool), s=np.array([[s]]), lateral=np.array([[ref.offset[idx] + 3.0]]),
                speed=np.array([[30.0]]), heading_offset=0.0)
    steer, pedal = worker.teacher.actions().reshape(-1, 2)[0]
    assert steer < 0  # + is left: the teacher steers right, back toward its line


def test_eval_cars_carry_no_label_and_record_nothing():
    worker = teaching_worker(n_worlds=2)
    tasks = iter([Task(EVAL, "", 1, 30.0), Task(TRAIN, "time_trial", 2, 1e3)])
    chunk = worker.collect(5, lambda wid: next(tasks))
    (batch,) = chunk.transitions.values()
    assert len(batch) == 5  # the training world's car only, one window a step (N = 1)
    assert np.isfinite(batch.teacher_action).all()
    assert "rollout_teacher" in chunk.timers


def test_a_window_carries_the_label_of_its_first_step_and_unlabelled_parts_read_nan():
    writer = NStepWriter(1, 2, 2, n_step=2, gamma=0.5)
    obs = lambda v: np.full((1, 2), v, np.float32)  # noqa: E731
    act = np.zeros((1, 2), np.float32)
    no = np.zeros(1, bool)
    assert len(writer.add(obs(0), act, np.ones(1), obs(1), no, no, teacher_action=np.full((1, 2), 0.1, np.float32))) == 0
    window = writer.add(obs(1), act, np.ones(1), obs(2), no, no, teacher_action=np.full((1, 2), 0.2, np.float32))
    np.testing.assert_allclose(window.teacher_action, [[0.1, 0.1]])
    table = ReplayTable("t", 4, 2, 2)
    plain = TransitionBatch(*window[:6])
    table.add(plain)
    table.add(window)
    got = table.gather(np.array([0, 1]))
    assert np.isnan(got.teacher_action[0]).all() and np.allclose(got.teacher_action[1], 0.1)
    both = TransitionBatch.concat([plain, window])
    assert np.isnan(both.teacher_action[0]).all() and np.allclose(both.teacher_action[1], 0.1)


def batch(seed=0, b=16, obs_dim=5, labelled=8):
    r = np.random.default_rng(seed)
    teacher = r.uniform(-1, 1, size=(b, 2)).astype(np.float32)
    teacher[labelled:] = np.nan
    return TransitionBatch(
        obs=r.normal(size=(b, obs_dim)).astype(np.float32),
        action=r.uniform(-1, 1, size=(b, 2)).astype(np.float32),
        reward=r.normal(size=(b, 1)).astype(np.float32),
        next_obs=r.normal(size=(b, obs_dim)).astype(np.float32),
        done=np.zeros((b, 1), np.float32),
        discount=np.full((b, 1), 0.97, np.float32),
        teacher_action=teacher,
    )


def tiny(**kw):
    return QRSACConfig(hidden=[32, 32], n_quantiles=8, batch_size=16, policy_dropout=0.0, **kw)


def test_the_imitation_term_matches_a_loop_over_the_labelled_rows():
    learner = QRSACLearner(5, 2, tiny(seed=1, teacher_weight=0.5, teacher_q_filter=False))
    b = batch()
    policy = copy.deepcopy(learner.policy)  # the critic step leaves the policy as it is
    m = learner.update(b)
    total = 0.0
    for i in range(8):
        mean, _ = policy.distribution(torch.as_tensor(b.obs[i : i + 1]))
        total += sum((torch.tanh(mean[0, k]).item() - b.teacher_action[i, k]) ** 2 for k in range(2))
    assert m["loss_teacher"] == pytest.approx(total / 8, rel=1e-5)
    assert m["teacher_kept"] == 1.0 and m["teacher_rows"] == 0.5 and m["teacher_weight"] == 0.5


def test_the_q_filter_keeps_only_rows_whose_teacher_action_the_critics_prefer():
    learner = QRSACLearner(5, 2, tiny(seed=2, teacher_weight=0.5))
    m = learner.update(batch())
    assert 0.0 <= m["teacher_kept"] <= 1.0
    # a teacher the critics rate far below the policy keeps no row: pull its Q down for its action
    learner = QRSACLearner(5, 2, tiny(seed=2, teacher_weight=0.5))
    b = batch()
    critics = learner.critics
    original = critics.forward

    def pessimistic(obs, act):  # the teacher's rows are those evaluated outside the policy pass
        out = original(obs, act)
        return out - 1e3 if not act.requires_grad and len(obs) == 8 else out

    critics.forward = pessimistic
    assert learner.update(b)["teacher_kept"] == 0.0


def test_teacher_weight_decays_to_its_floor():
    cfg = tiny(teacher_weight=2.0, teacher_decay_updates=100, teacher_floor=0.25)
    assert [cfg.teacher_weight_at(u) for u in (0, 50, 75, 100, 1000)] == [2.0, 1.0, 0.5, 0.5, 0.5]
    assert tiny(teacher_weight=2.0).teacher_weight_at(10**6) == 2.0


def test_without_the_teacher_labels_change_nothing_in_the_update():
    a = QRSACLearner(5, 2, tiny(seed=3))
    b = QRSACLearner(5, 2, tiny(seed=3))
    labelled = batch()
    plain = TransitionBatch(*labelled[:6])
    for _ in range(3):
        torch.manual_seed(0)
        ma = a.update(labelled)
        torch.manual_seed(0)
        mb = b.update(plain)
    assert "loss_teacher" not in ma
    for pa, pb in zip(a.policy.parameters(), b.policy.parameters()):
        assert torch.equal(pa, pb)
    for pa, pb in zip(a.critics.parameters(), b.critics.parameters()):
        assert torch.equal(pa, pb)


def test_the_teacher_pace_is_the_fastest_clean_one_and_is_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("SOPHY_RUNS_DIR", str(tmp_path))
    track, car = get_track("oval"), get_car("gt3")
    found = fastest_clean_pace(track, car)
    assert 0.8 <= found.pace <= 1.0 and np.isfinite(found.lap_s)
    assert found.ratio == pytest.approx(found.lap_s / found.reference_lap_s)
    cached = list((tmp_path / "cache" / "teacher").glob("*.json"))
    assert len(cached) == 1
    assert fastest_clean_pace(track, car) == found


def test_the_imitation_only_start_learns_the_labels_alone_then_hands_over_to_rl():
    learner = QRSACLearner(5, 2, tiny(seed=4, teacher_weight=2.0, teacher_only_updates=2))
    b = batch()
    first = learner.update(b)
    assert first["teacher_only"] == 1.0 and first["teacher_kept"] == 1.0
    # no Q term: the imitation and the entropy term alone
    assert first["loss_policy"] == pytest.approx(2.0 * first["loss_teacher"] + 0.01 * first["log_prob_mean"], rel=1e-5)
    learner.update(b)
    third = learner.update(b)
    assert third["teacher_only"] == 0.0
    assert third["loss_policy"] != pytest.approx(2.0 * third["loss_teacher"], rel=1e-3)


def test_the_handover_takes_the_weight_from_its_value_at_competence_to_its_floor():
    cfg = tiny(teacher_weight=5.0, teacher_decay_updates=20000, teacher_floor=0.2, teacher_handover_evals=2,
               teacher_handover_updates=1000, teacher_handover_floor=0.0)
    # before the hand-over (or without one) the update-count schedule alone
    assert cfg.teacher_weight_at(3000) == pytest.approx(4.25)
    assert cfg.teacher_weight_at(3000, handover_at=5000) == pytest.approx(4.25)
    # from 4.25 at its start (update 3000) to 0 over 1,000 updates, then 0 for good
    at = [cfg.teacher_weight_at(u, handover_at=3000) for u in (3000, 3500, 4000, 10**6)]
    assert at == pytest.approx([4.25, 2.125, 0.0, 0.0])
    assert cfg.teacher_weight_at(4000, handover_at=3000) == 0.0  # exactly: the update is then pure RL
    # a floor above 0 holds, and never above what the schedule says
    kept = tiny(teacher_weight=5.0, teacher_decay_updates=20000, teacher_floor=0.2, teacher_handover_floor=0.3,
                teacher_handover_updates=0)
    assert kept.teacher_weight_at(100, handover_at=100) == pytest.approx(1.5)
    assert kept.teacher_weight_at(19_000, handover_at=100) == pytest.approx(1.0)  # the schedule's floor


def test_once_handed_over_to_weight_0_the_update_is_the_pure_rl_update():
    a = QRSACLearner(5, 2, tiny(seed=3, teacher_weight=2.0, teacher_only_updates=10, teacher_handover_evals=1,
                                teacher_handover_updates=0))
    b = QRSACLearner(5, 2, tiny(seed=3))
    assert a.start_handover() and not a.start_handover()  # the first start holds
    labelled = batch()
    for _ in range(3):
        torch.manual_seed(0)
        ma = a.update(labelled)
        torch.manual_seed(0)
        b.update(TransitionBatch(*labelled[:6]))
    assert ma["teacher_weight"] == 0.0 and "loss_teacher" not in ma
    for pa, pb in zip([*a.policy.parameters(), *a.critics.parameters()], [*b.policy.parameters(), *b.critics.parameters()]):
        assert torch.equal(pa, pb)
    # and the hand-over's start is part of the learner's state
    c = QRSACLearner(5, 2, a.config)
    c.load_state_dict(a.state_dict())
    assert c.handover_at == 0


def test_the_handover_can_slow_the_policys_learning_and_a_resume_keeps_it():
    cfg = tiny(seed=6, teacher_weight=2.0, teacher_handover_evals=1, teacher_handover_policy_lr=1e-5)
    learner = QRSACLearner(5, 2, cfg)
    learner.update(batch())
    assert learner.policy_opt.param_groups[0]["lr"] == cfg.policy_lr
    learner.start_handover()
    assert learner.policy_opt.param_groups[0]["lr"] == 1e-5
    assert learner.critic_opt.param_groups[0]["lr"] == cfg.critic_lr  # the critics learn as before
    resumed = QRSACLearner(5, 2, cfg)
    resumed.load_state_dict(learner.state_dict())
    assert resumed.policy_opt.param_groups[0]["lr"] == 1e-5 and resumed.handover_at == 1


def test_a_handover_with_the_filter_filters_and_one_mid_way_still_imitates():
    learner = QRSACLearner(5, 2, tiny(seed=5, teacher_weight=2.0, teacher_q_filter=False, teacher_handover_evals=1,
                                      teacher_handover_updates=100, teacher_handover_filter=True))
    before = learner.update(batch())
    assert before["teacher_kept"] == 1.0  # no filter before the hand-over
    learner.start_handover()
    critics, original = learner.critics, learner.critics.forward
    learner.critics.forward = lambda obs, act: original(obs, act) - (1e3 if not act.requires_grad and len(obs) == 8 else 0)
    learner.update(batch())
    after = learner.update(batch())  # 1 of the 100 updates into the hand-over
    critics.forward = original
    assert after["teacher_weight"] == pytest.approx(2.0 * 0.99) and after["teacher_kept"] == 0.0


def test_after_the_handover_the_imitation_counts_only_the_distance_past_its_margin():
    cfg = tiny(seed=7, teacher_weight=2.0, teacher_q_filter=False, teacher_handover_evals=1,
               teacher_handover_floor=1.0, teacher_handover_margin=0.5)
    learner = QRSACLearner(5, 2, cfg)
    b = batch()
    policy = copy.deepcopy(learner.policy)
    learner.start_handover()
    m = learner.update(b)
    mean, _ = policy.distribution(torch.as_tensor(b.obs[:8]))
    past = torch.relu((torch.tanh(mean) - torch.as_tensor(b.teacher_action[:8])).abs() - 0.5)
    assert m["loss_teacher"] == pytest.approx(float(past.pow(2).sum(dim=1).mean()), rel=1e-5, abs=1e-7)
    assert m["teacher_weight"] == 2.0  # a floor of 1.0 keeps the scheduled weight


def test_a_car_is_clear_of_traffic_only_with_no_active_car_that_close_either_way():
    from sophy.rollout.worker import clear_of_traffic
    from sophy.sim.world import World

    oval = get_track("oval")
    world = World(oval, get_car("gt3"), 2, 3)
    active = np.array([[True, True, True], [True, False, True]])
    # world 0: cars 20 m apart and one alone; world 1: a parked car beside car 0, and car 2
    # 15 m behind car 0 across the line
    s = np.array([[10.0, 30.0, 200.0], [10.0, 15.0, oval.length_m - 5.0]])
    world.reset(active, s, np.zeros((2, 3)), np.full((2, 3), 20.0))
    assert clear_of_traffic(world, 25.0)[[0, 1, 2, 3, 5]].tolist() == [False, False, True, False, False]
    assert clear_of_traffic(world, 12.0)[[0, 1, 2, 3, 5]].tolist() == [True, True, True, True, True]


def test_with_teacher_clear_m_a_car_in_traffic_carries_no_label():
    behind = {"name": "behind", "share": 1.0, "opponents": 1, "opponent_kind": "ai", "formation": "behind",
              "spacing_m": [8.0, 12.0], "time_limit_s": 100.0}
    task = lambda wid: Task(TRAIN, "behind", 3, 1e3)  # noqa: E731
    for clear_m, labelled in ((0.0, True), (50.0, False)):
        worker = teaching_worker(scenario=behind, n_cars=2, clear_m=clear_m)
        chunk = worker.collect(3, task)
        (batch,) = chunk.transitions.values()
        assert len(batch) == 3  # the agent car's windows
        assert np.isfinite(batch.teacher_action).all() == labelled
        assert np.isnan(batch.teacher_action).all() == (not labelled)
