"""The teacher as a proposal: candidate actions valued by the critics, and the choice among them.

IBRL (Hu, Mirchandani, Sadigh, RSS 2024) and PEX (Zhang et al., ICLR 2023): a driver that can be
asked for its action in any state proposes it beside the policy's, and the critics choose.
Acting executes the chosen candidate; the critics' target bootstraps from the candidate chosen at
the next state, so a state's value is at least what the better of the two makes of it. The actor
itself learns from the RL loss alone and is taken wherever the critics rate it higher.

Candidate 0 is always the policy's action; candidates ``1..P`` are the teacher's (one per pace
factor, ``QRSACConfig.proposal_paces``), NaN where a row has no proposal. Shapes: candidates
``[C, B, A]``, their quantiles ``[K, C, B, M]``, values and choices ``[C, B]`` and ``[B]``.
These are pure functions of tensors: the learner's target and the acting driver share them.
"""

from __future__ import annotations

import math

import torch


def pessimistic_value(quantiles: torch.Tensor, share: float = 1.0) -> torch.Tensor:
    """The lower-tail value of stacked critics' quantiles ``[K, ..., M] -> [...]``: per critic,
    the mean of its lowest ``ceil(share * M)`` quantiles (sorted, so a critic whose outputs cross
    still gives its lower tail), then the least over the critics. ``share = 1`` is
    :func:`sophy.agent.losses.critic_value`'s rule, the min over critics of their means."""
    m = quantiles.shape[-1]
    keep = max(1, int(math.ceil(share * m - 1e-9)))
    if keep >= m:
        per_critic = quantiles.mean(dim=-1)
    else:
        per_critic = quantiles.sort(dim=-1).values[..., :keep].mean(dim=-1)
    return per_critic.min(dim=0).values


def fill_candidates(policy_action: torch.Tensor, proposals: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
    """Candidates ``[C, B, A]`` and their validity ``[C, B]`` from the policy's action ``[B, A]``
    and the proposals ``[B, P, A]`` (NaN rows: none; None: no proposals, C = 1). An invalid
    proposal is filled with the policy's action, so the critics see finite inputs everywhere."""
    if proposals is None:
        return policy_action.unsqueeze(0), torch.ones(1, policy_action.shape[0], dtype=torch.bool)
    prop = proposals.to(policy_action.dtype).transpose(0, 1)  # [P, B, A]
    valid = ~torch.isnan(prop).any(dim=-1)  # [P, B]
    prop = torch.where(valid.unsqueeze(-1), prop, policy_action.unsqueeze(0))
    ones = torch.ones(1, policy_action.shape[0], dtype=torch.bool)
    return torch.cat([policy_action.unsqueeze(0), prop]), torch.cat([ones, valid])


def choose(values: torch.Tensor, valid: torch.Tensor, margin: float = 0.0, temperature: float = 0.0,
           generator: torch.Generator | None = None, actor: bool = True) -> torch.Tensor:
    """The chosen candidate per row ``[B]`` from values ``[C, B]`` and validity ``[C, B]``.

    A teacher candidate (index >= 1) counts ``margin`` higher than its value: the policy's
    action is taken only where it beats every valid proposal by more than that. Without
    ``actor`` the policy's action is no candidate where a row has a proposal (the critics
    choose among the teacher's paces alone). Hard choice (``temperature`` 0): the highest,
    ties to the lowest index after the margin (so to the policy at margin 0). Soft: a draw from
    ``softmax(value / T)`` over the valid candidates, ``T = temperature x`` the mean spread
    (highest less lowest valid value) over the rows with a choice: the scale of this project's
    Q is tens, not IBRL's [0, 1].
    """
    v = values.clone()
    if v.shape[0] > 1 and margin:
        v[1:] += margin
    valid = valid.clone()
    if not actor and valid.shape[0] > 1:
        valid[0] = ~valid[1:].any(dim=0)  # the policy's action only where no proposal is
    v = torch.where(valid, v, torch.full_like(v, -math.inf))
    if temperature <= 0 or v.shape[0] == 1:
        return v.argmax(dim=0)  # torch's argmax returns the first of equal maxima
    several = valid.sum(dim=0) > 1
    if not bool(several.any()):
        return v.argmax(dim=0)
    low = torch.where(valid, v, torch.full_like(v, math.inf)).min(dim=0).values
    spread = (v.max(dim=0).values - low)[several].mean()
    scale = temperature * float(spread.clamp_min(1e-6))
    probs = torch.softmax(v / scale, dim=0)  # invalid candidates (-inf): probability 0
    return torch.multinomial(probs.T, 1, generator=generator).squeeze(1)


def take(candidates: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """The chosen candidate of each row: ``[C, B, ...]`` by ``index [B]`` -> ``[B, ...]``."""
    return candidates[index, torch.arange(candidates.shape[1])]


def chosen_quantiles(quantiles: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """The stacked critics' quantiles of the chosen candidate: ``[K, C, B, M]`` -> ``[K, B, M]``."""
    rows = torch.arange(quantiles.shape[2])
    return quantiles[:, index, rows]


def residual_action(teacher: torch.Tensor, residual: torch.Tensor, scale: float) -> torch.Tensor:
    """The bounded residual's action ``clip(teacher + scale * residual, -1, 1)`` (``residual``
    is the policy's squashed ``tanh(u)``); a row without a teacher action (NaN) takes the
    policy's own action."""
    missing = torch.isnan(teacher).any(dim=-1, keepdim=True)
    base = torch.where(missing, torch.zeros_like(teacher), teacher)
    composed = (base + scale * residual).clamp(-1.0, 1.0)
    return torch.where(missing, residual, composed)
