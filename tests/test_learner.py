"""The QR-SAC update step, its config presets and the learner's checkpoint round trip."""

import copy

import numpy as np
import pytest
import torch

from sophy.agent.config import QRSACConfig
from sophy.agent.qr_sac import QRSACLearner, load_checkpoint
from sophy.agent.policy import Policy
from sophy.core.batch import TransitionBatch
from sophy.core.errors import CheckpointError, SophyInputError


def tiny(**kw):
    return QRSACConfig(hidden=[32, 32], n_quantiles=8, batch_size=16, **kw)


def batch(seed=0, b=16, obs_dim=5, act_dim=2, reward_scale=1.0):
    r = np.random.default_rng(seed)
    return TransitionBatch(
        obs=r.normal(size=(b, obs_dim)).astype(np.float32),
        action=r.uniform(-1, 1, size=(b, act_dim)).astype(np.float32),
        reward=(reward_scale * r.normal(size=(b, 1))).astype(np.float32),
        next_obs=r.normal(size=(b, obs_dim)).astype(np.float32),
        done=(r.uniform(size=(b, 1)) < 0.2).astype(np.float32),
        discount=np.full((b, 1), 0.97, np.float32),
    )


def test_update_moves_networks_targets_by_polyak_and_counts():
    learner = QRSACLearner(5, 2, tiny(seed=1))
    pol0 = copy.deepcopy(learner.policy.state_dict())
    tgt0 = [p.clone() for p in learner.target_critics.parameters()]
    m = learner.update(batch())
    assert learner.updates == 1 and learner.samples_seen == 16
    assert any(not torch.equal(pol0[k], v) for k, v in learner.policy.state_dict().items())
    for t0, t, c in zip(tgt0, learner.target_critics.parameters(), learner.critics.parameters()):
        torch.testing.assert_close(t, 0.995 * t0 + 0.005 * c)
    for key in ("loss_critic", "loss_policy", "critic_grad_norm", "policy_grad_norm", "alpha", "time_learner_update_s"):
        assert np.isfinite(m[key])
    assert m["alpha"] == 0.01


def test_critic_gradients_clipped_to_global_norm_and_pre_clip_norm_logged():
    learner = QRSACLearner(5, 2, tiny(critic_clip_norm=0.5, critic_lr=1.0))
    critic0 = [p.detach().clone() for p in learner.critics.parameters()]
    m = learner.update(batch(reward_scale=1e3))  # huge targets: gradients far above the clip
    assert m["critic_grad_norm"] > 0.5
    # Adam normalises step sizes, so check the clip on the gradients Adam saw instead.
    # (the critics' parameters are views of one buffer, which Adam steps as one tensor)
    norm = torch.linalg.vector_norm(learner.critic_opt.state[learner.critic_flat.flat]["exp_avg"] / (1 - 0.9))
    assert norm == pytest.approx(0.5, rel=1e-4)
    assert any(not torch.equal(a, b) for a, b in zip(critic0, learner.critics.parameters()))


def test_auto_alpha_is_optional_and_moves_alpha():
    fixed = QRSACLearner(5, 2, tiny())
    for _ in range(3):
        fixed.update(batch())
    assert fixed.alpha == 0.01
    auto = QRSACLearner(5, 2, tiny(auto_alpha=True, alpha=0.1, alpha_lr=0.1))
    auto.update(batch())
    assert auto.alpha != pytest.approx(0.1)


def test_checkpoint_round_trip_gives_identical_actions_and_next_update(tmp_path):
    learner = QRSACLearner(5, 2, tiny(seed=3))
    for i in range(3):
        learner.update(batch(i))
    path = learner.save(tmp_path / "ckpt" / "checkpoint.pt", extra={"epoch": 3})
    assert list(path.parent.iterdir()) == [path]  # no temporary file left behind
    restored = QRSACLearner.restore(path)
    assert restored.updates == 3 and restored.samples_seen == 48
    obs = np.random.default_rng(9).normal(size=(4, 5)).astype(np.float32)
    np.testing.assert_array_equal(learner.act(obs, explore=False), restored.act(obs, explore=False))
    # restore() also restored the (process-wide) torch RNG, so the restored learner's next update
    # draws the same action noise and dropout masks as the original's continuation would.
    m2 = restored.update(batch(7))
    torch.set_rng_state(load_checkpoint(path)["rng"]["torch"])  # rewind for the original
    m1 = learner.update(batch(7))
    for key in ("loss_critic", "loss_policy", "critic_grad_norm"):
        assert m1[key] == m2[key]
    for a, b in zip(learner.critics.parameters(), restored.critics.parameters()):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    for a, b in zip(learner.policy.parameters(), restored.policy.parameters()):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert load_checkpoint(path)["extra"] == {"epoch": 3}


def test_policy_loads_from_checkpoint_and_matches_learner(tmp_path):
    learner = QRSACLearner(5, 2, tiny(seed=4))
    learner.update(batch())
    learner.save(tmp_path / "checkpoint.pt")
    policy = Policy.from_checkpoint(tmp_path)  # a folder works too
    obs = np.random.default_rng(1).normal(size=(3, 5)).astype(np.float32)
    np.testing.assert_array_equal(policy.act(obs, explore=False), learner.act(obs, explore=False))
    explored = policy.act(obs, explore=True)
    assert explored.shape == (3, 2) and np.all(np.abs(explored) <= 1)
    assert policy.version == 1


def test_missing_and_corrupt_checkpoints_raise_one_line_errors(tmp_path):
    with pytest.raises(CheckpointError, match="no such checkpoint"):
        load_checkpoint(tmp_path / "nothing.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="corrupt checkpoint"):
        QRSACLearner.restore(bad)
    other = tmp_path / "other.pt"
    torch.save({"weights": 1}, other)
    with pytest.raises(CheckpointError, match="not a sophy"):
        load_checkpoint(other)


@pytest.mark.parametrize("preset", ["qr_sac", "qr_sac_paper"])
def test_algo_presets_load(preset):
    cfg = QRSACConfig.preset(preset)
    if preset == "qr_sac_paper":  # the paper's QR-SAC, untouched by the CPU study
        assert cfg.hidden == [2048] * 4 and cfg.batch_size == 1024
        assert (cfg.policy_lr, cfg.critic_lr, cfg.gamma, cfg.n_step) == (2.5e-5, 5e-5, 0.9896, 7)
        assert cfg.alpha == 0.01 and not cfg.auto_alpha
        assert not cfg.critic_layer_norm and cfg.policy_ema_tau == 0.0
    else:  # the CPU default the README's study chose
        assert cfg.auto_alpha and cfg.n_step == 3 and cfg.critic_layer_norm and cfg.policy_ema_tau == 0.002
    assert cfg.tau == 0.005 and cfg.critic_clip_norm == 10


def test_bad_algo_values_are_input_errors():
    with pytest.raises(SophyInputError, match="gamma"):
        QRSACConfig(gamma=1.5)
    with pytest.raises(SophyInputError, match="unknown key"):
        QRSACConfig.from_dict({"hiden": [4]})


def test_acting_policy_is_the_exponential_moving_average_of_the_trained_policy(tmp_path):
    tau = 0.3
    learner = QRSACLearner(5, 2, tiny(seed=5, policy_ema_tau=tau))
    assert learner.acting_policy is not learner.policy
    # loop reference: ema_k = (1 - tau) ema_{k-1} + tau policy_k, from ema_0 = policy_0
    ema = {k: v.clone() for k, v in learner.policy.state_dict().items()}
    for i in range(4):
        learner.update(batch(i))
        for k, v in learner.policy.state_dict().items():
            ema[k] = (1 - tau) * ema[k] + tau * v
    for k, v in learner.acting_policy.state_dict().items():
        torch.testing.assert_close(v, ema[k])
        assert not torch.equal(v, learner.policy.state_dict()[k])  # it lags the trained policy
    weights = learner.policy_weights()
    for k, v in weights.items():
        torch.testing.assert_close(v, ema[k])
    # checkpoints keep both; the acting policy is what Policy loads and what a restore resumes
    learner.save(tmp_path / "checkpoint.pt")
    obs = np.random.default_rng(2).normal(size=(3, 5)).astype(np.float32)
    np.testing.assert_array_equal(Policy.from_checkpoint(tmp_path).act(obs, explore=False), learner.act(obs, explore=False))
    restored = QRSACLearner.restore(tmp_path / "checkpoint.pt")
    for a, b in zip(restored.acting_policy.parameters(), learner.acting_policy.parameters()):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    plain = QRSACLearner(5, 2, tiny(seed=5))
    assert plain.acting_policy is plain.policy and plain.state_dict()["acting_policy"] is None
    with pytest.raises(SophyInputError, match="policy_ema_tau"):
        tiny(policy_ema_tau=1.5)


def test_warm_start_takes_the_networks_with_fresh_counters_and_refuses_misfits(tmp_path):
    from sophy.learner.trainer import Trainer, TrainerConfig
    from sophy.replay import ReplayConfig

    donor = QRSACLearner(5, 2, tiny(seed=3, policy_ema_tau=0.1))
    for k in range(3):
        donor.update(batch(seed=k))
    path = donor.save(tmp_path / "donor.pt")
    replay = ReplayConfig(capacity_total=1000, min_fill=10)
    trainer = Trainer(5, tiny(seed=9, policy_ema_tau=0.1), replay, {"a": 1.0}, TrainerConfig(), tmp_path / "run")
    trainer.init_weights(path)
    assert trainer.learner.updates == 0 and trainer.epoch == 0 and trainer.car_steps == 0
    obs = np.random.default_rng(0).normal(size=(4, 5)).astype(np.float32)
    np.testing.assert_array_equal(trainer.learner.act(obs, explore=False), donor.act(obs, explore=False))
    for mine, theirs in zip(trainer.learner.target_critics.parameters(), donor.target_critics.parameters()):
        assert torch.equal(mine, theirs)
    assert not trainer.learner.critic_opt.state  # optimiser moments start fresh
    with pytest.raises(SophyInputError, match="5 features, this config 6"):
        Trainer(6, tiny(), replay, {"a": 1.0}, TrainerConfig(), tmp_path / "r2").init_weights(path)
    with pytest.raises(SophyInputError, match="algo.hidden"):
        Trainer(5, QRSACConfig(hidden=[16], n_quantiles=8), replay, {"a": 1.0}, TrainerConfig(), tmp_path / "r3").init_weights(path)


def test_the_learner_keeps_freed_memory_for_the_next_update_on_glibc():
    import platform

    from sophy.core.allocator import keep_freed_memory

    if platform.libc_ver()[0] != "glibc":
        pytest.skip("glibc's mallopt only")
    assert keep_freed_memory() is True and keep_freed_memory() is True  # once per process, then cached


def test_behaviour_cloning_pulls_the_policy_toward_demo_actions_only_where_asked():
    b = batch(seed=4)
    demo_rows = np.zeros(16, bool)
    demo_rows[:8] = True
    target = np.tile(np.array([[0.8, -0.6]], np.float32), (16, 1))
    b = TransitionBatch(b.obs, np.where(demo_rows[:, None], target, b.action).astype(np.float32), b.reward,
                        b.next_obs, b.done, b.discount)

    def gap(learner):
        with torch.no_grad():
            mean, _ = learner.policy.distribution(torch.as_tensor(b.obs[:8]))
        return float((torch.tanh(mean) - torch.as_tensor(target[:8])).pow(2).sum(-1).mean())

    runs = {}
    for name, cfg, rows in (("off", tiny(seed=2, policy_dropout=0.0, policy_lr=2e-3), demo_rows),
                            ("no rows", tiny(seed=2, policy_dropout=0.0, policy_lr=2e-3, bc_weight=5.0), None),
                            ("bc", tiny(seed=2, policy_dropout=0.0, policy_lr=2e-3, bc_weight=5.0, bc_q_filter=False), demo_rows)):
        learner = QRSACLearner(5, 2, cfg)
        before = gap(learner)
        for _ in range(40):
            m = learner.update(b, demo_rows=rows)
        runs[name] = (before, gap(learner), m)
    # without the option, or without demo rows, the update is the plain one: same seed, same result
    assert runs["off"][1] == pytest.approx(runs["no rows"][1], abs=1e-6)
    assert "loss_bc" not in runs["off"][2] and "loss_bc" not in runs["no rows"][2]
    before, after, m = runs["bc"]
    assert after < 0.2 * before and after < 0.5 * runs["off"][1]
    assert m["bc_kept"] == 1.0 and m["loss_bc"] >= 0.0


def test_q_filter_keeps_only_rows_whose_demo_action_the_critics_prefer():
    cfg = tiny(seed=5, bc_weight=1.0, policy_dropout=0.0)
    b = batch(seed=6)
    m = QRSACLearner(5, 2, cfg).update(b, demo_rows=np.ones(16, bool))
    # the reference: the same seed replayed by hand, Q(s, a_demo) from the critics before their
    # step, Q(s, a_pi) after it, for the action the policy step draws
    fresh = QRSACLearner(5, 2, cfg)
    obs, act, reward, next_obs, done, discount = fresh._tensors(b)
    _, _, quantiles, _ = fresh._critic_step(obs, act, reward, next_obs, done, discount, fresh.alpha)
    with torch.no_grad():
        q_demo = quantiles.mean(2).min(0).values
        mean, log_std = fresh.policy.distribution(obs)
        action, _ = fresh.policy.draw(mean, log_std)
        q_pi = fresh.critics(obs, action).mean(2).min(0).values
    expected = float((q_demo > q_pi).float().mean())
    assert 0.0 < expected < 1.0  # the case is not trivial
    assert m["bc_kept"] == pytest.approx(expected)
    with pytest.raises(SophyInputError, match="bc_weight"):
        tiny(bc_weight=-1.0)


def test_the_direct_adam_step_is_adams_own_step():
    from sophy.agent.qr_sac import adam, adam_step

    torch.manual_seed(0)
    a = torch.nn.Parameter(torch.randn(1000))
    b = torch.nn.Parameter(a.detach().clone())
    opt_a, opt_b = adam([a], 1e-2), adam([b], 1e-2)
    for i in range(4):
        grad = torch.randn(1000)
        a.grad, b.grad = grad.clone(), grad.clone()
        if i == 2:  # a new rate in the group (the hand-over's) is the one the kernel takes
            for opt in (opt_a, opt_b):
                opt.param_groups[0]["lr"] = 3e-3
        opt_a.step()
        adam_step(opt_b)
        assert torch.equal(a, b)
    for key in ("step", "exp_avg", "exp_avg_sq"):
        assert torch.equal(opt_a.state[a][key], opt_b.state[b][key])
    assert opt_b.state_dict()["state"][0]["step"].dtype == opt_a.state_dict()["state"][0]["step"].dtype


def test_an_update_from_float16_observations_is_the_float32_one():
    """A float16 replay hands its observations over as stored; the learner widens them exactly."""
    b32 = batch()
    b32 = b32.with_fields(obs=b32.obs.astype(np.float16).astype(np.float32),
                          next_obs=b32.next_obs.astype(np.float16).astype(np.float32))
    b16 = b32.with_fields(obs=b32.obs.astype(np.float16), next_obs=b32.next_obs.astype(np.float16))
    one = QRSACLearner(5, 2, tiny(seed=3, auto_alpha=True))  # each seeds torch's generator: one at a time
    m32 = [one.update(b32) for _ in range(2)][-1]
    two = QRSACLearner(5, 2, tiny(seed=3, auto_alpha=True))
    m16 = [two.update(b16) for _ in range(2)][-1]
    assert m32["loss_critic"] == m16["loss_critic"] and m32["alpha"] == m16["alpha"]
    for p, q in zip(one.critics.parameters(), two.critics.parameters()):
        assert torch.equal(p, q)
