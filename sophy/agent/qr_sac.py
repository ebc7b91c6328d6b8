"""The QR-SAC learner: one update step, and all learner state as one object with save/restore.

The loop that uses it::

    learner = QRSACLearner(obs_dim, act_dim, QRSACConfig())
    for batch in replay.batches():          # an iterator of stratified TransitionBatch
        metrics = learner.update(batch)     # named losses, pre-clip grad norms, timers
        if learner.updates % epoch_len == 0:
            broadcast(learner.policy_weights())
            learner.save(run_dir / "checkpoint.pt", extra={"epoch": ...})

A checkpoint holds the networks, the target critics, the optimisers, the counters, alpha, the
RNG states and the config; it is written to a temporary file and renamed, so a crash never
leaves a half-written checkpoint behind.
"""

from __future__ import annotations

import copy
import io
import math
import os
import pickle
import tempfile
import time
import zipfile
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch

from sophy.agent.config import QRSACConfig
from sophy.agent.flat import FlatParams, flatten_adam_state
from sophy.agent.networks import QuantileCritics, SquashedGaussianPolicy
from sophy.agent.precision import compute_dtype, precision_label, resolve_precision
from sophy.agent.losses import (bc_loss, bootstrap_target, critic_loss, critic_value, minimum_quantile, policy_loss,
                                polyak_update)
from sophy.agent import proposal
from sophy.core.allocator import keep_freed_memory
from sophy.core.batch import TransitionBatch
from sophy.core.errors import CheckpointError, DivergenceError

CHECKPOINT_FORMAT = "sophy.qr_sac/1"
#: The prefix of the critics' entries in :meth:`QRSACLearner.policy_weights` (a proposal run).
CRITIC_PREFIX = "critics."


def _grad_norm(params: list[torch.nn.Parameter]) -> torch.Tensor:
    grads = [p.grad for p in params if p.grad is not None]
    if not grads:
        return torch.zeros(())
    return torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads)))


def adam(params, lr: float) -> torch.optim.Adam:
    """Adam with its fused CPU kernel where this torch has one (one pass over all tensors: 3 ms
    -> 0.35 ms a step for the CPU preset's critics on 2 cores), else the multi-tensor one."""
    params = list(params)
    try:
        return torch.optim.Adam(params, lr=lr, fused=True)
    except (RuntimeError, TypeError, ValueError):
        return torch.optim.Adam(params, lr=lr, foreach=True)


def adam_step(opt: torch.optim.Optimizer) -> None:
    """``opt.step()`` for a fused Adam, without the optimiser's Python wrapper around the kernel
    (its hooks, grouping and checks: about 0.1 ms a call on 2 cores, and an update makes three):
    the same state, step count and fused kernel as ``torch.optim.Adam(fused=True)``. Any other
    optimiser, or an option the kernel call here does not pass, goes through ``opt.step()``."""
    group = opt.param_groups[0]
    kernel = getattr(torch, "_fused_adam_", None)
    plain = (isinstance(opt, torch.optim.Adam) and len(opt.param_groups) == 1 and group.get("fused")
             and not any(group.get(k) for k in ("amsgrad", "maximize", "weight_decay", "decoupled_weight_decay",
                                                 "differentiable", "capturable"))
             and not isinstance(group["lr"], torch.Tensor))
    if kernel is None or not plain:
        opt.step()
        return
    params = [p for p in group["params"] if p.grad is not None]
    states = []
    for p in params:
        state = opt.state[p]
        if not state:  # as Adam's own first step lays it out (a float32 step for the fused kernel)
            state["step"] = torch.zeros((), dtype=torch.float32)
            state["exp_avg"] = torch.zeros_like(p, memory_format=torch.preserve_format)
            state["exp_avg_sq"] = torch.zeros_like(p, memory_format=torch.preserve_format)
        states.append(state)
    if not params:
        return
    steps = [s["step"] for s in states]
    torch._foreach_add_(steps, 1)
    beta1, beta2 = group["betas"]
    kernel(params, [p.grad for p in params], [s["exp_avg"] for s in states], [s["exp_avg_sq"] for s in states], [],
           steps, amsgrad=False, lr=group["lr"], beta1=beta1, beta2=beta2, weight_decay=0.0, eps=group["eps"],
           maximize=False, grad_scale=None, found_inf=None)


def _keep_kernel_flags(opt: torch.optim.Optimizer, flags: dict[str, Any]) -> None:
    """``load_state_dict`` restores a saved group's ``fused``/``foreach`` flags (an older
    checkpoint's None would bring back the slow per-tensor loop): keep this optimiser's."""
    for group in opt.param_groups:
        group.update(flags)


class Imitation(NamedTuple):
    """One imitation term of the policy loss (:meth:`QRSACLearner._policy_step`): the rows of the
    batch it covers, their target actions, ``Q(s, a_target)`` for the Q filter (None: unfiltered),
    its weight and its margin (:func:`losses.bc_loss`)."""

    name: str  # "bc" (the demo rows' actions) or "teacher" (the teacher's labels)
    rows: torch.Tensor
    target: torch.Tensor
    q_target: torch.Tensor | None
    weight: float
    margin: float = 0.0


class QRSACLearner:
    """Soft actor-critic with quantile critics and N-step targets (docs/paper.md §5)."""

    def __init__(self, obs_dim: int, act_dim: int, config: QRSACConfig | None = None):
        self.config = config = config or QRSACConfig()
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        keep_freed_memory()  # an update reuses the same tensors' memory (sophy/core/allocator.py)
        if config.threads:
            torch.set_num_threads(config.threads)
        torch.manual_seed(config.seed)
        #: "bf16" or "fp32": the hidden layers' matmuls (config.precision, resolved on this CPU)
        self.precision = resolve_precision(config.precision)
        self.precision_label = precision_label(self.precision)
        self.np_rng = np.random.default_rng(config.seed)
        self.policy = SquashedGaussianPolicy(obs_dim, act_dim, config.hidden, config.policy_dropout)
        self.policy.attach_mask_rng(self.np_rng)  # the update's dropout masks, checkpointed with it
        if config.residual:  # a residual on the teacher: none at the start, explored around it
            init_residual_head(self.policy, config.residual_init_std)
        self.critics = QuantileCritics(obs_dim, act_dim, config.hidden, config.n_quantiles, config.n_critics,
                                       config.critic_layer_norm)
        self.target_critics = copy.deepcopy(self.critics).requires_grad_(False)
        # The acting policy: an EMA of the trained one (config.policy_ema_tau), or the policy itself.
        self.acting_policy = copy.deepcopy(self.policy).requires_grad_(False) if config.policy_ema_tau > 0 else self.policy
        if self.acting_policy is not self.policy:
            self.acting_policy.attach_mask_rng(None)
        low = compute_dtype(self.precision)
        for net in (self.policy, self.critics, self.target_critics, self.acting_policy):
            net.compute_dtype = low
        # each network's parameters as one buffer (sophy/agent/flat.py): one optimiser kernel,
        # norm, clip and Polyak average, and in bf16 a shadow the forward reads without casting
        self.policy_flat = FlatParams(self.policy, low)
        self.critic_flat = FlatParams(self.critics, low)
        self.target_flat = FlatParams(self.target_critics, low)
        # the acting policy's own buffer, for its one-lerp Polyak average (None: it is the policy)
        self.acting_flat = FlatParams(self.acting_policy) if self.acting_policy is not self.policy else None
        self.policy_opt = adam([self.policy_flat.flat], config.policy_lr)
        self.critic_opt = adam([self.critic_flat.flat], config.critic_lr)
        self.log_alpha = torch.tensor(float(np.log(max(config.alpha, 1e-12))), requires_grad=config.auto_alpha)
        self.alpha_opt = adam([self.log_alpha], config.alpha_lr) if config.auto_alpha else None
        self.target_entropy = float(-act_dim if config.target_entropy is None else config.target_entropy)
        self.updates = 0
        self.samples_seen = 0
        #: the update at which the hand-over from the teacher began (None: not yet; see
        #: ``QRSACConfig.teacher_handover_evals``)
        self.handover_at: int | None = None
        #: a proposal run's target, summed over its updates: rows with a teacher candidate at s',
        #: and those of them that bootstrapped from the policy's action
        self.target_proposed = 0
        self.target_rl = 0

    # ------------------------------------------------------------------ acting
    @property
    def alpha(self) -> float:
        return float(self.log_alpha.detach().exp()) if self.config.auto_alpha else self.config.alpha

    def act(self, obs: np.ndarray, explore: bool = True) -> np.ndarray:
        """Actions in [-1, 1] for a batch of observations: sampled, or the squashed mean. In
        float32 whatever the update's precision, as a :class:`~sophy.agent.policy.Policy` acts."""
        net = self.acting_policy
        dtype, net.compute_dtype = net.compute_dtype, None
        try:
            with torch.no_grad():
                o = torch.as_tensor(np.asarray(obs, dtype=np.float32))
                return (net.sample(o)[0] if explore else net.exploit(o)).numpy()
        finally:
            net.compute_dtype = dtype

    def policy_weights(self) -> dict[str, torch.Tensor]:
        """A detached copy of the acting policy's parameters, for the rollout workers; with the
        teacher as a proposal also the critics' (keys ``critics.*``), which choose when acting."""
        weights = {k: v.detach().clone() for k, v in self.acting_policy.state_dict().items()}
        if self.config.proposes:
            weights.update({f"{CRITIC_PREFIX}{k}": v.detach().clone() for k, v in self.critics.state_dict().items()})
        return weights

    def start_handover(self) -> bool:
        """Begin the hand-over from the teacher at this update (the run calls it once its evals
        show competence; ``QRSACConfig.teacher_handover_evals``). Returns False if one began
        already: the first start holds."""
        if self.handover_at is not None:
            return False
        self.handover_at = self.updates
        if self.config.teacher_handover_policy_lr is not None:  # kept in the optimiser's state
            for group in self.policy_opt.param_groups:
                group["lr"] = self.config.teacher_handover_policy_lr
        return True

    # ------------------------------------------------------------------ update
    # One gradient step in the paper's order: the critics (with the teacher's candidates in the
    # target for a proposal run), the actor (with the imitation terms for the loss role), the
    # temperature, then the targets.
    def update(self, batch: TransitionBatch, demo_rows: np.ndarray | None = None) -> dict[str, float]:
        """One gradient step on the critics, then the policy (and alpha), then Polyak.

        ``demo_rows`` (a boolean mask over the batch) marks demonstrations; with
        ``bc_weight > 0`` the policy also clones their actions (:func:`losses.bc_loss`).
        """
        cfg = self.config
        t0 = time.perf_counter()
        obs, act, reward, next_obs, done, discount = self._tensors(batch)
        alpha = self.alpha
        metrics: dict[str, float] = {}
        loss_critic, critic_grad_norm, quantiles, target = self._critic_step(
            obs, act, reward, next_obs, done, discount, alpha, batch.next_proposals, metrics)
        t1 = time.perf_counter()
        imitation, only = self._imitation_terms(batch, demo_rows, obs, act, quantiles, metrics)
        loss_policy, policy_grad_norm, log_prob = self._actor_step(batch, obs, alpha, imitation, only, metrics)
        if self.alpha_opt is not None and not metrics.get("residual_critic_only"):
            # the temperature's loss -log_alpha (E[log pi] + target entropy) is linear in
            # log_alpha: its gradient is written down, not traced (autograd cost 0.2 ms here)
            drive = float(log_prob.detach().mean()) + self.target_entropy
            metrics["loss_alpha"] = -float(self.log_alpha.detach()) * drive
            self.log_alpha.grad = torch.tensor(-drive, dtype=self.log_alpha.dtype)
            adam_step(self.alpha_opt)

        t2 = time.perf_counter()
        polyak_update(self.target_critics, self.critics, cfg.tau)
        if self.acting_policy is not self.policy:
            polyak_update(self.acting_policy, self.policy, cfg.policy_ema_tau)
        self.updates += 1
        self.samples_seen += len(batch)
        metrics.update(
            loss_critic=float(loss_critic.detach()),
            loss_policy=float(loss_policy.detach()),
            critic_grad_norm=float(critic_grad_norm),
            policy_grad_norm=float(policy_grad_norm),
            alpha=alpha,
            q_mean=float(quantiles.detach().mean()),
            target_mean=float(target.mean()),
            log_prob_mean=float(log_prob.detach().mean()),
            time_learner_update_s=time.perf_counter() - t0,
            # named timers of the update's phases (critics with their target, policy and alpha,
            # then the Polyak averages and the metrics' reads)
            time_critic_step_s=t1 - t0,
            time_policy_step_s=t2 - t1,
        )
        metrics["time_polyak_and_metrics_s"] = time.perf_counter() - t2
        return metrics

    def _imitation_terms(self, batch: TransitionBatch, demo_rows, obs, act, quantiles,
                         metrics: dict[str, float]) -> tuple[list[Imitation], bool]:
        """The imitation terms of the actor's loss (``teacher_role: loss``, or a proposal with
        ``proposal_imitation``): cloning the demo rows (``bc_weight``) and the teacher's labels
        at their scheduled weight; and whether this is the imitation-only start."""
        cfg = self.config
        imitation: list[Imitation] = []
        if cfg.bc_weight > 0 and demo_rows is not None and np.any(demo_rows):
            rows = torch.as_tensor(np.asarray(demo_rows, bool))
            q_demo = critic_value(quantiles.detach()[:, rows]) if cfg.bc_q_filter else None
            imitation.append(Imitation("bc", rows, act[rows], q_demo, cfg.bc_weight))
        if not cfg.imitates:
            return imitation, False
        weight = cfg.teacher_weight_at(self.updates, self.handover_at)
        metrics["teacher_weight"] = weight
        if weight <= 0 or batch.teacher_action is None:  # at 0 the update is the pure-RL one
            return imitation, False
        labelled = ~np.isnan(batch.teacher_action[:, 0])
        if not labelled.any():
            return imitation, False
        handed_over = self.handover_at is not None
        only = self.updates < cfg.teacher_only_updates and not handed_over
        rows = torch.as_tensor(labelled)
        a_teacher = torch.as_tensor(batch.teacher_action[labelled], dtype=torch.float32)
        q_teacher = None
        filtered = (cfg.teacher_q_filter and self.updates >= cfg.teacher_q_filter_from) or (
            cfg.teacher_handover_filter and handed_over)
        if filtered and not only:
            with torch.no_grad():  # the critics just updated, as the policy pass sees them
                q_teacher = critic_value(self.critics(obs[rows], a_teacher))
        imitation = [] if only else imitation
        margin = cfg.teacher_handover_margin if handed_over else 0.0
        imitation.append(Imitation("teacher", rows, a_teacher, q_teacher, weight, margin))
        metrics.update(teacher_rows=float(labelled.mean()), teacher_only=float(only))
        return imitation, only

    def _actor_step(self, batch: TransitionBatch, obs, alpha: float, imitation: list[Imitation], only: bool,
                    metrics: dict[str, float]):
        """The policy's step (:meth:`_policy_step`); a residual run's judges the action on the
        teacher's, and skips the step during its critic-only start."""
        cfg = self.config
        teacher_obs = _teacher_of(batch.teacher_action, len(batch), self.act_dim) if cfg.residual else None
        if cfg.residual and self.updates < cfg.residual_critic_only_updates:  # the critics learn alone first
            metrics["residual_critic_only"] = 1.0
            with torch.no_grad():
                log_prob = self.policy.sample(obs)[1]
            return torch.zeros(()), torch.zeros(()), log_prob
        return self._policy_step(obs, alpha, imitation, metrics, only, teacher_obs)

    def _tensors(self, batch: TransitionBatch) -> tuple[torch.Tensor, ...]:
        """obs, action, scaled reward, next obs, done, discount ([B, 1] for the scalars). The
        observations come in the networks' compute dtype, cast once for the update's five passes
        (the networks' first matmuls would each cast them again), and from a float16 replay
        widened here, in torch (the replay hands them over as stored: ``replay/table.py``)."""
        f32 = torch.float32
        low = compute_dtype(self.precision) or f32
        return (
            torch.as_tensor(batch.obs).to(low),
            torch.as_tensor(batch.action, dtype=f32),
            torch.as_tensor(batch.reward, dtype=f32).reshape(-1, 1) * self.config.reward_scale,
            torch.as_tensor(batch.next_obs).to(low),
            torch.as_tensor(batch.done, dtype=f32).reshape(-1, 1),
            torch.as_tensor(batch.discount, dtype=f32).reshape(-1, 1),
        )

    def _critic_step(self, obs, act, reward, next_obs, done, discount, alpha: float, next_proposals=None,
                     metrics: dict[str, float] | None = None):
        """Critics: y = R + gamma^k (1 - done) (Z_argmin(s', a') - alpha log pi(a'|s')); the
        guard checks the loss, gradient and values before the optimiser steps. With the teacher
        as a proposal, ``a'`` is the better of the target policy's sample and the teacher's
        candidates at ``s'`` by the acting rule (:mod:`sophy.agent.proposal`), and the entropy
        term counts only where the policy's action is the one taken (none without
        ``backup_entropy``)."""
        cfg = self.config
        with torch.no_grad():
            next_action, next_log_prob = self.policy.sample(next_obs)
            if cfg.residual:
                next_teacher = _teacher_of(None if next_proposals is None else next_proposals[:, 0], len(next_obs),
                                           self.act_dim)
                next_action = proposal.residual_action(next_teacher, next_action, cfg.residual_scale)
            if cfg.proposes and cfg.proposal_target and next_proposals is not None:
                target = self._proposal_target(next_obs, next_action, next_log_prob, next_proposals, reward, done,
                                               discount, alpha, metrics)
            else:
                entropy_alpha = alpha if cfg.backup_entropy else 0.0
                target = bootstrap_target(
                    self.target_critics(next_obs, next_action), next_log_prob, reward, done, discount, entropy_alpha
                )
        quantiles = self.critics(obs, act)
        loss_critic = critic_loss(quantiles, target, cfg.huber_kappa)
        self.critic_flat.zero_grad()
        loss_critic.backward()
        self.critic_flat.collect_grads()
        critic_params = [self.critic_flat.flat]
        if cfg.critic_clip_norm:
            critic_grad_norm = torch.nn.utils.clip_grad_norm_(critic_params, cfg.critic_clip_norm)
        else:
            critic_grad_norm = _grad_norm(critic_params)
        self._guard(critic_loss=loss_critic, critic_grad_norm=critic_grad_norm,
                    q_abs_max=quantiles.detach().abs().max(), target_abs_max=target.abs().max())
        adam_step(self.critic_opt)
        self.critic_flat.refresh()
        return loss_critic, critic_grad_norm, quantiles, target

    def _proposal_target(self, next_obs, next_action, next_log_prob, next_proposals, reward, done, discount,
                         alpha: float, metrics: dict[str, float] | None):
        """``R + gamma^k (1 - done) (Z_argmin(s', a*) - alpha log pi(a*|s') [a* is pi's])``, ``a*``
        the candidate of the highest pessimistic value by the target critics."""
        cfg = self.config
        cands, valid = proposal.fill_candidates(next_action, torch.as_tensor(next_proposals))
        quantiles = self.target_critics.candidates(next_obs, cands)  # [K, C, B, M]
        values = proposal.pessimistic_value(quantiles, cfg.proposal_quantiles)
        index = proposal.choose(values, valid, cfg.proposal_margin, cfg.proposal_temperature, actor=cfg.proposal_actor)
        z = minimum_quantile(proposal.chosen_quantiles(quantiles, index))
        rl = (index == 0).unsqueeze(1).to(z.dtype)
        entropy = alpha * next_log_prob * rl if cfg.backup_entropy else 0.0
        has = valid[1:].any(dim=0)
        proposed, rl = int(has.sum()), int((index[has] == 0).sum())
        self.target_proposed += proposed
        self.target_rl += rl
        if metrics is not None:
            metrics["target_rl_share"] = rl / proposed if proposed else 1.0
            metrics["target_proposed_rows"] = proposed / max(int(has.numel()), 1)
        return reward + discount * (1.0 - done) * (z - entropy)

    def _policy_step(self, obs, alpha: float, imitation=(), metrics: dict[str, float] | None = None,
                     imitation_only: bool = False, teacher: torch.Tensor | None = None):
        """Policy: E[alpha log pi(a|s) - min_k mean_i Z_k,i(s, a)], a reparameterised. The critics
        are frozen for this pass, so the loss moves only the policy and no critic grads are computed.

        ``imitation``: :class:`Imitation` terms,
        each adding ``weight * max(mean|Q(s, a_pi)|, 1) * bc_loss`` on its rows from the same
        forward pass (its mean), Q-filtered where a Q is given (:func:`losses.bc_loss`). ``bc``
        clones the demo rows' actions; ``teacher`` the teacher's labels. With ``imitation_only``
        the loss is the terms, unscaled, and the entropy term alone; the critics are not run.
        With ``teacher`` (a residual run) the critics judge ``clip(teacher + residual_scale *
        action)``, the action the car executes."""
        self.critics.requires_grad_(False)
        mean, log_std = self.policy.distribution(obs)
        action, log_prob = self.policy.draw(mean, log_std)
        if teacher is not None:
            action = proposal.residual_action(teacher, action, self.config.residual_scale)
        value, scale = None, 1.0
        if imitation_only:  # keep the entropy term: with the mean's loss alone the log-std drifts
            loss_policy = alpha * log_prob.mean()
        else:
            q_pi = self.critics(obs, action)
            loss_policy = policy_loss(log_prob, q_pi, alpha)
            if imitation:
                value = critic_value(q_pi.detach())
                # at least 1: with fresh critics (Q near 0) the terms still act from the first update
                scale = value.abs().mean().clamp_min(1.0)
        for term in imitation:  # no Q target in the imitation-only start
            filtered = (term.q_target, value[term.rows]) if term.q_target is not None else (None, None)
            loss, kept = bc_loss(mean[term.rows], term.target, *filtered, margin=term.margin)
            loss_policy = loss_policy + term.weight * scale * loss
            metrics.update({f"loss_{term.name}": float(loss.detach()), f"{term.name}_kept": float(kept)})
        self.policy_flat.zero_grad()
        loss_policy.backward()
        self.policy_flat.collect_grads()
        self.critics.requires_grad_(True)
        policy_grad_norm = _grad_norm([self.policy_flat.flat])
        self._guard(policy_loss=loss_policy, policy_grad_norm=policy_grad_norm)
        adam_step(self.policy_opt)
        self.policy_flat.refresh()
        return loss_policy, policy_grad_norm, log_prob

    def _guard(self, **values: torch.Tensor) -> None:
        """Raise DivergenceError, before any optimiser step of this update, on a non-finite
        value or one beyond ``divergence_bound``."""
        bound = self.config.divergence_bound
        for name, value in values.items():
            x = float(value.detach()) if isinstance(value, torch.Tensor) else float(value)
            if not math.isfinite(x) or abs(x) > bound:
                raise DivergenceError(f"{name} = {x:.3g} at update {self.updates + 1} (bound {bound:g})")

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        return {
            "format": CHECKPOINT_FORMAT,
            "config": self.config.to_dict(),
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "policy": self.policy.state_dict(),
            "critics": self.critics.state_dict(),
            "target_critics": self.target_critics.state_dict(),
            "acting_policy": self.acting_policy.state_dict() if self.acting_policy is not self.policy else None,
            "policy_opt": self.policy_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
            "alpha_opt": self.alpha_opt.state_dict() if self.alpha_opt is not None else None,
            "counters": {"updates": self.updates, "samples_seen": self.samples_seen, "handover_at": self.handover_at,
                         "target_proposed": self.target_proposed, "target_rl": self.target_rl},
            "rng": {"torch": torch.get_rng_state(), "numpy": self.np_rng.bit_generator.state},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.load_weights(state)
        for opt, key in ((self.policy_opt, "policy_opt"), (self.critic_opt, "critic_opt")):
            flags = {k: opt.param_groups[0][k] for k in ("fused", "foreach")}
            opt.load_state_dict(flatten_adam_state(state[key]))  # a checkpoint of one state per tensor too
            _keep_kernel_flags(opt, flags)
        if self.alpha_opt is not None and state.get("alpha_opt") is not None:
            flags = {k: self.alpha_opt.param_groups[0][k] for k in ("fused", "foreach")}
            self.alpha_opt.load_state_dict(state["alpha_opt"])
            _keep_kernel_flags(self.alpha_opt, flags)
        self.updates = int(state["counters"]["updates"])
        self.samples_seen = int(state["counters"]["samples_seen"])
        handover = state["counters"].get("handover_at")  # absent in checkpoints before the hand-over
        self.handover_at = None if handover is None else int(handover)
        self.target_proposed = int(state["counters"].get("target_proposed", 0))  # absent before the proposal
        self.target_rl = int(state["counters"].get("target_rl", 0))
        torch.set_rng_state(state["rng"]["torch"])
        self.np_rng.bit_generator.state = state["rng"]["numpy"]

    def load_weights(self, state: dict[str, Any]) -> None:
        """The networks and the entropy temperature of ``state``; optimisers and counters stay."""
        self.policy.load_state_dict(state["policy"])
        self.critics.load_state_dict(state["critics"])
        self.target_critics.load_state_dict(state["target_critics"])
        if self.acting_policy is not self.policy:
            self.acting_policy.load_state_dict(state.get("acting_policy") or state["policy"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        for flat in (self.policy_flat, self.critic_flat, self.target_flat):
            flat.refresh()  # the loads copied into the float32 buffers

    def save(self, path: str | os.PathLike, extra: dict[str, Any] | None = None) -> Path:
        """Write the whole learner state (plus ``extra``, e.g. the run config) atomically."""
        state = self.state_dict()
        state["extra"] = extra or {}
        return save_atomic(state, path)

    @classmethod
    def restore(cls, path: str | os.PathLike) -> "QRSACLearner":
        """A learner rebuilt from a checkpoint, ready to continue from the same update."""
        state = load_checkpoint(path)
        learner = cls(state["obs_dim"], state["act_dim"], QRSACConfig.from_dict(state["config"]))
        learner.load_state_dict(state)
        return learner


def init_residual_head(policy: SquashedGaussianPolicy, std: float) -> None:
    """A residual policy's head at the start: a zero mean everywhere (the teacher's action
    exactly), and the log-std ``log(std)`` everywhere (its exploration around the teacher)."""
    from sophy.agent.networks import LOG_STD_MAX, LOG_STD_MIN

    frac = (math.log(std) - LOG_STD_MIN) / (0.5 * (LOG_STD_MAX - LOG_STD_MIN)) - 1.0  # tanh(raw)
    with torch.no_grad():
        policy.head.weight.zero_()
        policy.head.bias.zero_()
        policy.head.bias[policy.act_dim:] = math.atanh(frac)


def _teacher_of(labels: np.ndarray | None, rows: int, act_dim: int) -> torch.Tensor:
    """The teacher's actions of a batch's rows as a tensor, NaN where a row has none."""
    if labels is None:
        return torch.full((rows, act_dim), float("nan"))
    return torch.as_tensor(np.asarray(labels, np.float32))


def save_atomic(state: dict[str, Any], path: str | os.PathLike) -> Path:
    """``torch.save`` to a temporary file in the same folder, fsync, then rename over ``path``."""
    buffer = io.BytesIO()
    torch.save(state, buffer)
    return write_atomic(buffer.getvalue(), path)


def write_atomic(data: bytes, path: str | os.PathLike) -> Path:
    """``data`` to a temporary file in the same folder, fsync, then rename over ``path``: a
    reader finds the old file or the new one, whole."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    """Read a sophy checkpoint, or raise :class:`CheckpointError` with a one-line reason."""
    path = Path(path)
    if path.is_dir():
        path = path / "checkpoint.pt"
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint")
    try:
        state = torch.load(path, map_location="cpu", weights_only=False)
    except (RuntimeError, ValueError, EOFError, OSError, KeyError, AttributeError, ImportError,
            pickle.UnpicklingError, zipfile.BadZipFile) as exc:  # what torch raises on truncated or foreign files
        raise CheckpointError(f"{path}: corrupt checkpoint ({type(exc).__name__})") from None
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path}: not a sophy QR-SAC checkpoint")
    return state
