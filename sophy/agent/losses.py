"""QR-SAC losses as pure functions (docs/paper.md §5 and §9).

Shapes: rewards, dones, discounts and log-probs are ``[B, 1]`` (a ``[B]`` tensor would silently
broadcast to ``[B, B]``); quantiles are ``[B, M]``; stacked critics are ``[K, B, M]``.

Reduction of the quantile loss: the sum over the *predicted* quantiles and the mean over the
target quantiles and the batch, as in the paper's supplementary code. This is M times the
``1/M^2`` double mean, and it is the scale at which the paper's critic clip (global norm 10) was
set. The gradient norm is logged before clipping.
"""

from __future__ import annotations

import torch


def quantile_midpoints(m: int, dtype: torch.dtype = torch.float32, device=None) -> torch.Tensor:
    """tau_hat_i = (2i + 1) / (2M), i = 0..M-1."""
    return (2 * torch.arange(m, dtype=dtype, device=device) + 1) / (2 * m)


class _QuantileHuber(torch.autograd.Function):
    """Fused forward and analytic backward of the quantile Huber loss.

    With ``u = y_j - Z_i`` and ``c = clamp(u, -kappa, kappa)``, the Huber term is
    ``c (u - c / 2)`` and its derivative in ``u`` is ``c``; the quantile weight
    ``w = |tau_i - 1{u < 0}|`` is piecewise constant. So ``dL/dZ_i = -mean_j w c`` and
    ``dL/dy_j = sum_i w c / N``: one saved tensor, no autograd graph over ``[.., N, M]``.
    """

    @staticmethod
    def forward(ctx, pred, target, kappa):
        m, n = pred.shape[-1], target.shape[-1]
        tau = quantile_midpoints(m, pred.dtype, pred.device)
        u = target.unsqueeze(-1) - pred.unsqueeze(-2)  # [..., N (target j), M (pred i)]
        c = u.clamp(-kappa, kappa)
        weight = torch.where(u < 0, 1.0 - tau, tau)
        wc = weight * c
        loss = (wc * (u - 0.5 * c)).sum(dim=(-1, -2)) / (n * 1.0)
        ctx.save_for_backward(wc)
        ctx.n = n
        return loss

    @staticmethod
    def backward(ctx, grad_out):
        (wc,) = ctx.saved_tensors
        g = grad_out.unsqueeze(-1) / ctx.n
        grad_pred = -wc.sum(dim=-2) * g if ctx.needs_input_grad[0] else None
        grad_target = wc.sum(dim=-1) * g if ctx.needs_input_grad[1] else None
        return grad_pred, grad_target, None


class _QuantileHuberCompiled(torch.autograd.Function):
    """The same loss from one compiled pass (:mod:`sophy.agent.kernels`), for a constant target
    ``[B, N]`` (the critic update's): the kernel returns the gradient in ``pred`` with the loss,
    so nothing of size ``N x M`` is built or kept."""

    @staticmethod
    def forward(ctx, pred, target, kappa):
        from sophy.agent.kernels import quantile_huber_forward

        m = pred.shape[-1]
        rows = pred.detach().contiguous().reshape(-1, m)
        loss, grad = quantile_huber_forward(rows.numpy(), target.detach().contiguous().numpy(), kappa)
        ctx.save_for_backward(torch.from_numpy(grad).reshape(pred.shape))
        return torch.from_numpy(loss).reshape(pred.shape[:-1])

    @staticmethod
    def backward(ctx, grad_out):
        (grad,) = ctx.saved_tensors
        return grad * grad_out.unsqueeze(-1), None, None


def quantile_huber_loss(pred: torch.Tensor, target: torch.Tensor, kappa: float = 1.0) -> torch.Tensor:
    """Per-sample quantile Huber loss of ``pred [..., B, M]`` against ``target [..., B, N]``.

    ``rho_i(u) = |tau_hat_i - 1{u < 0}| * huber_kappa(u)`` with ``u = y_j - Z_i``; ``tau_hat``
    belongs to the predicted index i. Summed over i, averaged over j; returns ``[..., B]``.
    Leading dimensions broadcast, so all critics run in one call against one target.
    A constant float32 target ``[B, N]`` on the CPU takes the compiled one-pass kernel.
    """
    if pred.dim() < 2 or target.dim() < 2 or pred.shape[-2] != target.shape[-2]:
        raise ValueError(f"expected pred [B, M] and target [B, N], got {tuple(pred.shape)} and {tuple(target.shape)}")
    compiled = (target.dim() == 2 and not target.requires_grad and pred.dtype == target.dtype == torch.float32
                and pred.device.type == target.device.type == "cpu")
    return (_QuantileHuberCompiled if compiled else _QuantileHuber).apply(pred, target, float(kappa))


def minimum_quantile(quantiles: torch.Tensor) -> torch.Tensor:
    """Per sample, the quantiles of the critic with the smallest mean: ``[K, B, M] -> [B, M]``.

    Equation 1 of the paper (argmin). The supplementary listing's ``argmax`` is an erratum.
    """
    means = quantiles.mean(dim=2)  # [K, B]
    k = means.argmin(dim=0)  # [B]
    return quantiles[k, torch.arange(quantiles.shape[1], device=quantiles.device)]


def bootstrap_target(
    next_quantiles: torch.Tensor,
    next_log_prob: torch.Tensor,
    reward: torch.Tensor,
    done: torch.Tensor,
    discount: torch.Tensor | float,
    alpha: float,
) -> torch.Tensor:
    """``y_i = R + gamma^N (1 - done) (Z_k,i(s', a') - alpha log pi(a'|s'))``, ``[B, M]``.

    ``discount`` is ``gamma^N`` (a scalar) or the actual per-sample discount ``[B, 1]`` of windows
    cut short. Both the bootstrap and the entropy term are masked by ``done``; the entropy bonus
    is applied only at the bootstrap state.
    """
    for name, t in (("next_log_prob", next_log_prob), ("reward", reward), ("done", done)):
        if t.dim() != 2 or t.shape[1] != 1:
            raise ValueError(f"{name} must be [B, 1], got {tuple(t.shape)}")
    z = minimum_quantile(next_quantiles)
    return reward + discount * (1.0 - done) * (z - alpha * next_log_prob)


def critic_loss(quantiles: torch.Tensor, target: torch.Tensor, kappa: float = 1.0) -> torch.Tensor:
    """Sum over critics of the batch-mean quantile Huber loss; ``quantiles`` is ``[K, B, M]``."""
    return quantile_huber_loss(quantiles, target.detach(), kappa).mean(dim=-1).sum()


def policy_loss(log_prob: torch.Tensor, quantiles: torch.Tensor, alpha: float) -> torch.Tensor:
    """``E[alpha log pi(a|s) - min_k Q_k(s, a)]`` with ``Q_k`` the mean of critic k's quantiles."""
    if log_prob.dim() != 2 or log_prob.shape[1] != 1:
        raise ValueError(f"log_prob must be [B, 1], got {tuple(log_prob.shape)}")
    return (alpha * log_prob - critic_value(quantiles)).mean()


def critic_value(quantiles: torch.Tensor) -> torch.Tensor:
    """``min_k mean_i Z_k,i``: the pessimistic value of stacked critics ``[K, B, M] -> [B, 1]``."""
    return quantiles.mean(dim=2, keepdim=True).min(dim=0).values


def bc_loss(mean: torch.Tensor, demo_action: torch.Tensor, q_demo: torch.Tensor | None = None,
            q_policy: torch.Tensor | None = None, margin: float = 0.0) -> tuple[torch.Tensor, torch.Tensor]:
    """The behaviour-cloning term on demonstration rows, and the share of rows it kept.

    ``mean_d ||tanh(mu(s_d)) - a_d||^2``, summed over action dims and averaged over the demo
    rows. With both values given it is Q-filtered (Nair et al. 2018): a row counts only where
    the critics value the demonstrated action above the policy's, ``Q(s, a_d) > Q(s, a_pi)``, so
    the policy is pulled toward the demonstrator only where the demonstrator is still better.
    ``mean [D, A]`` (pre-tanh), ``demo_action [D, A]``, the values ``[D, 1]`` (detached).
    With ``margin > 0`` only each action's distance beyond the margin counts,
    ``sum_a max(|tanh(mu_a) - a_d,a| - margin, 0)^2``: a band around the target in which the
    term does not pull at all.
    """
    diff = torch.tanh(mean) - demo_action
    if margin > 0:
        diff = torch.relu(diff.abs() - margin)
    sq = diff.pow(2).sum(dim=-1, keepdim=True)  # [D, 1]
    if q_demo is None or q_policy is None:
        keep = torch.ones_like(sq)
    else:
        keep = (q_demo > q_policy).to(sq.dtype)
    return (keep * sq).mean(), keep.mean()


@torch.no_grad()
def polyak_update(target: torch.nn.Module, online: torch.nn.Module, tau: float) -> None:
    """``target <- (1 - tau) target + tau online``, in place: one lerp over the whole buffer
    where both networks keep their parameters flat (``sophy.agent.flat``), whose shadow it then
    refreshes; else one multi-tensor lerp."""
    t, o = getattr(target, "flat_params", None), getattr(online, "flat_params", None)
    if t is not None and o is not None:
        t.flat.lerp_(o.flat, tau)
        t.refresh()
        return
    torch._foreach_lerp_(list(target.parameters()), list(online.parameters()), tau)
