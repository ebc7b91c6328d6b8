"""QR-SAC pure functions against loop references and the docs/paper.md §9 examples."""

import math

import numpy as np
import pytest
import torch

from sophy.agent.networks import QuantileCritics, SquashedGaussianPolicy, squashed_log_prob
from sophy.agent.losses import (
    bc_loss,
    critic_value,
    bootstrap_target,
    critic_loss,
    minimum_quantile,
    policy_loss,
    polyak_update,
    quantile_huber_loss,
)


def loop_quantile_loss(pred, target, kappa=1.0):
    b, m = pred.shape
    n = target.shape[1]
    out = []
    for s in range(b):
        total = 0.0
        for j in range(n):
            for i in range(m):
                u = target[s, j] - pred[s, i]
                h = 0.5 * u * u if abs(u) <= kappa else kappa * (abs(u) - 0.5 * kappa)
                tau = (2 * i + 1) / (2 * m)
                total = total + abs(tau - (1.0 if u.item() < 0 else 0.0)) * h
        out.append(total / n)
    return torch.stack(out)


def test_quantile_huber_loss_and_gradients_match_loop():
    g = torch.Generator().manual_seed(0)
    pred = (torch.randn(5, 8, generator=g) * 2).requires_grad_()
    target = torch.randn(5, 8, generator=g) * 2
    fast = quantile_huber_loss(pred, target)
    (g_fast,) = torch.autograd.grad(fast.sum(), pred)
    pred2 = pred.detach().clone().requires_grad_()
    slow = loop_quantile_loss(pred2, target)
    (g_slow,) = torch.autograd.grad(slow.sum(), pred2)
    torch.testing.assert_close(fast, slow)
    torch.testing.assert_close(g_fast, g_slow)


def test_argmin_critic_selection_example():
    q1 = torch.tensor([[0.0, 4.0], [5.0, 5.0]])
    q2 = torch.tensor([[1.0, 2.0], [0.0, 9.0]])
    chosen = minimum_quantile(torch.stack([q1, q2]))
    torch.testing.assert_close(chosen, q2)


def test_target_masks_bootstrap_and_entropy_and_uses_discount():
    z = torch.stack([torch.full((2, 3), 10.0), torch.full((2, 3), 20.0)])
    logp = torch.tensor([[-1.0], [-1.0]])
    r = torch.tensor([[1.0], [1.0]])
    done = torch.tensor([[0.0], [1.0]])
    gamma, n, alpha = 0.9896, 7, 0.01
    y = bootstrap_target(z, logp, r, done, gamma**n, alpha)
    torch.testing.assert_close(y[0], torch.full((3,), 1.0 + gamma**n * (10.0 + alpha)))
    torch.testing.assert_close(y[1], torch.full((3,), 1.0))  # no bootstrap, no entropy
    per_sample = torch.tensor([[0.5], [0.25]])
    y2 = bootstrap_target(z, logp, r, torch.zeros(2, 1), per_sample, alpha)
    torch.testing.assert_close(y2[:, 0], 1.0 + per_sample[:, 0] * (10.0 + alpha))


def test_target_rejects_flat_shapes():
    import pytest

    z = torch.zeros(2, 4, 3)
    with pytest.raises(ValueError, match=r"\[B, 1\]"):
        bootstrap_target(z, torch.zeros(4), torch.zeros(4, 1), torch.zeros(4, 1), 0.9, 0.01)


def test_losses_move_only_their_own_networks():
    torch.manual_seed(0)
    pi = SquashedGaussianPolicy(4, 2, [16, 16])
    zc = QuantileCritics(4, 2, [16, 16], n_quantiles=8)
    obs = torch.randn(6, 4)
    a, logp = pi.sample(obs)
    lp = policy_loss(logp, zc(obs, a), alpha=0.01)
    lp.backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in pi.parameters())
    zc.zero_grad()
    pi.zero_grad()
    target = torch.randn(6, 8)
    lc = critic_loss(zc(obs, a.detach()), target)
    lc.backward()
    assert all(p.grad is None or p.grad.abs().sum() == 0 for p in pi.parameters())
    assert all(p.grad.abs().sum() > 0 for p in zc.parameters())


def test_log_prob_finite_and_correct_at_extremes():
    u = torch.tensor([[20.0, -20.0]], dtype=torch.float32)
    log_std = torch.tensor([[-40.0, 0.0]])
    eps = torch.tensor([[0.5, -1.0]])
    lp = squashed_log_prob(u, eps, log_std)
    assert torch.isfinite(lp).all()
    # float64 reference: Normal density from eps, Jacobian log(1 - tanh^2) = log(sech^2)
    ref = 0.0
    for k in range(2):
        ref += -0.5 * eps[0, k].item() ** 2 - log_std[0, k].item() - 0.5 * math.log(2 * math.pi)
        uk = abs(u[0, k].item())
        ref -= 2 * (math.log(2) - uk - math.log1p(math.exp(-2 * uk)))
    assert abs(lp.item() - ref) < 1e-3 * abs(ref)


def test_log_std_bounds_and_exploit_is_squashed_mean():
    torch.manual_seed(0)
    pi = SquashedGaussianPolicy(3, 2, [8])
    with torch.no_grad():
        pi.head.bias.fill_(1e4)
    mean, log_std = pi.distribution(torch.randn(4, 3))
    assert torch.all(log_std <= 4.0) and torch.all(log_std >= -40.0)
    a = pi.exploit(torch.zeros(1, 3))
    assert torch.all(a.abs() <= 1.0)
    assert pi.training  # exploit restores the mode


def test_polyak_update():
    a, b = torch.nn.Linear(3, 2), torch.nn.Linear(3, 2)
    before = [p.detach().clone() for p in a.parameters()]
    polyak_update(a, b, 0.005)
    for p, p0, q in zip(a.parameters(), before, b.parameters()):
        torch.testing.assert_close(p, 0.995 * p0 + 0.005 * q)


def test_batched_critics_match_separate_mlps():
    torch.manual_seed(0)
    zc = QuantileCritics(4, 2, [8, 8], n_quantiles=5, n_critics=2)
    obs, act = torch.randn(3, 4), torch.randn(3, 2)
    out = zc(obs, act)
    for k in range(2):
        x = torch.cat([obs, act], 1)
        for i, (w, b) in enumerate(zip(zc.weights, zc.biases)):
            x = x @ w[k] + b[k, 0]
            if i < len(zc.weights) - 1:
                x = torch.relu(x)
        torch.testing.assert_close(out[k], x)


def test_batched_quantile_loss_matches_per_critic_and_target_gradient():
    g = torch.Generator().manual_seed(1)
    pred = (torch.randn(2, 4, 6, generator=g) * 3).requires_grad_()
    target = (torch.randn(4, 5, generator=g) * 3).requires_grad_()
    both = quantile_huber_loss(pred, target, kappa=0.7)
    assert both.shape == (2, 4)
    gp, gt = torch.autograd.grad(both.sum(), [pred, target])
    for k in range(2):
        p = pred[k].detach().clone().requires_grad_()
        t = target.detach().clone().requires_grad_()
        ref = loop_quantile_loss(p, t, kappa=0.7)
        torch.testing.assert_close(both[k], ref)
        rp, rt = torch.autograd.grad(ref.sum(), [p, t])
        torch.testing.assert_close(gp[k], rp)
        if k == 0:
            total_rt = rt
        else:
            total_rt = total_rt + rt
    torch.testing.assert_close(gt, total_rt)


def test_layer_norm_critics_match_separate_linear_layernorm_relu_stacks():
    """The batched LayerNorm critics against K plain nn.Sequential(Linear, LayerNorm, ReLU, ...)."""
    torch.manual_seed(0)
    zc = QuantileCritics(4, 2, [8, 6], n_quantiles=5, n_critics=2, layer_norm=True)
    with torch.no_grad():  # non-trivial gains and biases, so a wrong index would show
        for g, b in zip(zc.norm_gains, zc.norm_biases):
            g.uniform_(0.5, 1.5)
            b.uniform_(-0.3, 0.3)
    obs, act = torch.randn(7, 4), torch.randn(7, 2)
    out = zc(obs, act)
    for k in range(2):
        layers = []
        for i, (w, b) in enumerate(zip(zc.weights, zc.biases)):
            lin = torch.nn.Linear(w.shape[1], w.shape[2])
            with torch.no_grad():
                lin.weight.copy_(w[k].T)
                lin.bias.copy_(b[k, 0])
            layers.append(lin)
            if i < len(zc.weights) - 1:
                norm = torch.nn.LayerNorm(w.shape[2])
                with torch.no_grad():
                    norm.weight.copy_(zc.norm_gains[i][k, 0])
                    norm.bias.copy_(zc.norm_biases[i][k, 0])
                layers += [norm, torch.nn.ReLU()]
        reference = torch.nn.Sequential(*layers)(torch.cat([obs, act], 1))
        torch.testing.assert_close(out[k], reference)
    # the normalised hidden layers make the output invariant to a rescaled first layer
    with torch.no_grad():
        zc.weights[0].mul_(10.0)
        zc.biases[0].mul_(10.0)
    torch.testing.assert_close(zc(obs, act), out, rtol=1e-4, atol=1e-4)


def test_layer_norm_option_reaches_the_learner_and_its_gradients():
    from sophy.agent.config import QRSACConfig
    from sophy.agent.qr_sac import QRSACLearner
    from sophy.core.batch import TransitionBatch

    learner = QRSACLearner(4, 2, QRSACConfig(hidden=[8, 8], n_quantiles=4, batch_size=8, critic_layer_norm=True))
    assert learner.critics.layer_norm and len(learner.critics.norm_gains) == 2
    r = np.random.default_rng(0)
    batch = TransitionBatch(r.normal(size=(8, 4)).astype(np.float32), r.uniform(-1, 1, (8, 2)).astype(np.float32),
                            r.normal(size=(8, 1)).astype(np.float32), r.normal(size=(8, 4)).astype(np.float32),
                            np.zeros((8, 1), np.float32), np.full((8, 1), 0.97, np.float32))
    before = [g.detach().clone() for g in learner.critics.norm_gains]
    learner.update(batch)
    assert any(not torch.equal(b, g) for b, g in zip(before, learner.critics.norm_gains))
    assert not QRSACLearner(4, 2, QRSACConfig(hidden=[8, 8], n_quantiles=4)).critics.norm_gains


def test_bc_loss_matches_a_loop_with_and_without_the_q_filter():
    g = torch.Generator().manual_seed(3)
    mean = torch.randn(6, 2, generator=g)
    demo = torch.rand(6, 2, generator=g) * 2 - 1
    q_demo = torch.randn(6, 1, generator=g)
    q_pi = torch.randn(6, 1, generator=g)
    kept_rows, total = 0, 0.0
    for i in range(6):
        sq = sum((math.tanh(float(mean[i, j])) - float(demo[i, j])) ** 2 for j in range(2))
        if float(q_demo[i]) > float(q_pi[i]):
            kept_rows += 1
            total += sq
    loss, kept = bc_loss(mean, demo, q_demo, q_pi)
    assert float(loss) == pytest.approx(total / 6, rel=1e-5) and float(kept) == pytest.approx(kept_rows / 6)
    plain, all_kept = bc_loss(mean, demo)
    expected = sum(sum((math.tanh(float(mean[i, j])) - float(demo[i, j])) ** 2 for j in range(2)) for i in range(6)) / 6
    assert float(plain) == pytest.approx(expected, rel=1e-5) and float(all_kept) == 1.0
    # the gradient pulls tanh(mean) toward the demonstrated action
    m = mean.clone().requires_grad_(True)
    bc_loss(m, demo)[0].backward()
    assert torch.all(torch.sign(m.grad) == torch.sign(torch.tanh(mean) - demo))


def test_bc_loss_with_a_margin_counts_only_the_distance_past_it():
    g = torch.Generator().manual_seed(4)
    mean = torch.randn(6, 2, generator=g)
    demo = torch.rand(6, 2, generator=g) * 2 - 1
    expected = sum(max(abs(math.tanh(float(mean[i, j])) - float(demo[i, j])) - 0.3, 0.0) ** 2
                   for i in range(6) for j in range(2)) / 6
    assert float(bc_loss(mean, demo, margin=0.3)[0]) == pytest.approx(expected, rel=1e-5)
    # inside the band: no loss and no pull
    inside = torch.atanh(demo.clamp(-0.9, 0.9) + 0.05).requires_grad_(True)
    loss, _ = bc_loss(inside, demo.clamp(-0.9, 0.9), margin=0.1)
    loss.backward()
    assert float(loss) == 0.0 and torch.all(inside.grad == 0)


def test_critic_value_is_the_smallest_critic_mean():
    q = torch.tensor([[[1.0, 3.0], [0.0, 0.0]], [[2.0, 0.0], [5.0, 7.0]]])  # [K=2, B=2, M=2]
    assert critic_value(q).flatten().tolist() == [1.0, 0.0]
