"""The learner's speed paths held to their plain references: the precision choice and its fp32
fallback, bf16 hidden layers with float32 outputs and checkpoints, the cheap dropout masks,
the split first critic layer and the compiled quantile loss."""

import numpy as np
import pytest
import torch

from sophy.agent import precision as precision_mod
from sophy.agent.config import QRSACConfig
from sophy.agent.losses import _QuantileHuber, quantile_huber_loss
from sophy.agent.networks import MaskDropout, QuantileCritics, SquashedGaussianPolicy
from sophy.agent.policy import Policy
from sophy.agent.precision import precision_label, resolve_precision
from sophy.agent.qr_sac import QRSACLearner, load_checkpoint
from sophy.core.batch import TransitionBatch
from sophy.core.errors import SophyInputError


def tiny(**kw):
    return QRSACConfig(hidden=[32, 32], n_quantiles=8, batch_size=16, **kw)


def batch(seed=0, b=16, obs_dim=5):
    r = np.random.default_rng(seed)
    return TransitionBatch(
        obs=r.normal(size=(b, obs_dim)).astype(np.float32),
        action=r.uniform(-1, 1, size=(b, 2)).astype(np.float32),
        reward=r.normal(size=(b, 1)).astype(np.float32),
        next_obs=r.normal(size=(b, obs_dim)).astype(np.float32),
        done=np.zeros((b, 1), np.float32),
        discount=np.full((b, 1), 0.97, np.float32),
    )


def test_auto_takes_bf16_only_on_matrix_units_and_forced_values_stand():
    assert resolve_precision("auto", units="amx") == "bf16"
    assert resolve_precision("auto", units="avx512-bf16") == "fp32"
    assert resolve_precision("auto", units="none") == "fp32"
    assert resolve_precision("fp32", units="amx") == "fp32"
    warned = []
    assert resolve_precision("bf16", units="none", warn=warned.append) == "bf16"
    assert len(warned) == 1 and "without bf16 matrix units" in warned[0]
    assert precision_label("bf16", units="amx") == "bf16-amx"
    assert precision_label("bf16", units="none") == "bf16-emulated"
    assert precision_label("fp32", units="amx") == "fp32"
    with pytest.raises(SophyInputError, match="precision"):
        tiny(precision="fp16")


def test_forced_fp32_falls_back_on_a_machine_with_matrix_units(monkeypatch):
    monkeypatch.setattr(precision_mod, "cpu_bf16_units", lambda: "amx")
    auto = QRSACLearner(5, 2, tiny(seed=1))
    assert auto.precision == "bf16" and auto.precision_label == "bf16-amx"
    assert auto.critics.compute_dtype == torch.bfloat16 and auto.policy.compute_dtype == torch.bfloat16
    fp32 = QRSACLearner(5, 2, tiny(seed=1, precision="fp32"))
    assert fp32.precision == "fp32" and fp32.precision_label == "fp32"
    for net in (fp32.policy, fp32.critics, fp32.target_critics, fp32.acting_policy):
        assert net.compute_dtype is None
    m = fp32.update(batch())
    assert np.isfinite(m["loss_critic"])


def test_bf16_keeps_float32_outputs_weights_and_checkpoints_that_load_without_matrix_units(tmp_path, monkeypatch):
    learner = QRSACLearner(5, 2, tiny(seed=2, precision="bf16"))  # emulated here if the CPU has no AMX
    assert learner.critics.compute_dtype == torch.bfloat16
    obs, act = torch.randn(16, 5), torch.rand(16, 2) * 2 - 1
    q = learner.critics(obs, act)
    assert q.dtype == torch.float32
    mean, log_std = learner.policy.distribution(obs)
    assert mean.dtype == log_std.dtype == torch.float32
    # bf16 hidden layers stay close to the float32 network (bf16 keeps 8 bits of mantissa)
    learner.critics.compute_dtype = None
    q32 = learner.critics(obs, act)
    learner.critics.compute_dtype = torch.bfloat16
    assert (q - q32).abs().max() <= 0.05 * q32.abs().max() + 1e-3
    for _ in range(3):
        m = learner.update(batch())
    assert all(np.isfinite(m[k]) for k in ("loss_critic", "loss_policy", "q_mean"))
    path = learner.save(tmp_path / "checkpoint.pt")
    state = load_checkpoint(path)
    for key in ("policy", "critics", "target_critics"):
        assert all(t.dtype == torch.float32 for t in state[key].values())
    for opt in ("policy_opt", "critic_opt"):
        for entry in state[opt]["state"].values():
            assert all(v.dtype == torch.float32 for v in entry.values() if v.dim() > 0)
    # a machine without bf16 units: the acting policy drives in fp32 from the same checkpoint
    monkeypatch.setattr(precision_mod, "cpu_bf16_units", lambda: "none")
    policy = Policy.from_checkpoint(path)
    assert policy.net.compute_dtype is None
    learner.policy.compute_dtype = None
    np.testing.assert_array_equal(policy.act(obs.numpy(), explore=False), learner.policy.exploit(obs).numpy())


def test_mask_dropout_keeps_the_rate_scale_and_gradient_and_replays_from_its_generator():
    drop = MaskDropout(0.1)
    drop.rng = np.random.default_rng(7)
    x = torch.ones(400, 500, requires_grad=True)
    y = drop(x)
    kept = y.detach() != 0
    assert kept.float().mean().item() == pytest.approx(0.9, abs=0.003)
    torch.testing.assert_close(y.detach()[kept], torch.full((int(kept.sum()),), 1 / 0.9))
    y.sum().backward()
    torch.testing.assert_close(x.grad, y.detach())  # d(x * mask / 0.9)/dx = mask / 0.9
    drop.rng = np.random.default_rng(7)
    assert torch.equal(drop(x).detach(), y.detach())  # the same generator state, the same mask
    drop.eval()
    assert drop(x) is x


def test_learner_dropout_masks_come_from_its_checkpointed_generator():
    learner = QRSACLearner(5, 2, tiny(seed=4))
    masks = [m for m in learner.policy.modules() if isinstance(m, MaskDropout)]
    assert masks and all(m.rng is learner.np_rng for m in masks)


def test_split_first_layer_of_the_policy_pass_matches_the_one_matmul_layer():
    torch.manual_seed(0)
    critics = QuantileCritics(7, 2, [16, 16], n_quantiles=4, n_critics=2, layer_norm=True).requires_grad_(False)
    obs = torch.randn(9, 7)
    act = (torch.rand(9, 2) * 2 - 1).requires_grad_()
    split = critics(obs, act)  # the action needs a gradient, the observations do not: split path
    (g_split,) = torch.autograd.grad(split.sum(), act)
    act2 = act.detach().clone().requires_grad_()
    obs2 = obs.clone().requires_grad_()  # both need one: the single-matmul path
    joint = critics(obs2, act2)
    (g_joint,) = torch.autograd.grad(joint.sum(), act2)
    torch.testing.assert_close(split, joint)
    torch.testing.assert_close(g_split, g_joint)


def test_compiled_quantile_loss_matches_the_torch_expression_for_stacked_critics():
    g = torch.Generator().manual_seed(3)
    pred = (torch.randn(2, 6, 8, generator=g) * 3).requires_grad_()
    target = torch.randn(6, 8, generator=g) * 3
    fast = quantile_huber_loss(pred, target, kappa=0.7)
    (g_fast,) = torch.autograd.grad((fast * torch.arange(12.0).reshape(2, 6)).sum(), pred)
    pred2 = pred.detach().clone().requires_grad_()
    slow = _QuantileHuber.apply(pred2, target, 0.7)
    (g_slow,) = torch.autograd.grad((slow * torch.arange(12.0).reshape(2, 6)).sum(), pred2)
    torch.testing.assert_close(fast, slow)
    torch.testing.assert_close(g_fast, g_slow)


def test_policy_head_runs_in_float32_under_bf16():
    net = SquashedGaussianPolicy(5, 2, [16, 16], dropout=0.0)
    net.compute_dtype = torch.bfloat16
    mean, log_std = net.distribution(torch.randn(3, 5))
    assert mean.dtype == torch.float32 and log_std.dtype == torch.float32
