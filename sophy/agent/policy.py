"""The acting side of a trained agent: a policy network loaded from weights or a checkpoint.

Rollout workers and selection races hold one :class:`Policy` per agent kind and drive all of its
cars with one batched forward pass per step. With the teacher as a proposal
(``QRSACConfig.teacher_role``) it also holds the critics, and :meth:`Policy.choose` picks, per
car, among the policy's action and the teacher's candidates by their pessimistic value
(:mod:`sophy.agent.proposal`); the teacher itself lives above this layer
(:class:`sophy.scenarios.hybrid.HybridDriver`).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import torch

from sophy.agent import proposal
from sophy.agent.config import QRSACConfig
from sophy.agent.qr_sac import CRITIC_PREFIX, load_checkpoint
from sophy.agent.networks import QuantileCritics, SquashedGaussianPolicy


class Policy:
    def __init__(self, obs_dim: int, act_dim: int, config: QRSACConfig, seed: int = 0):
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.config = config
        self.net = SquashedGaussianPolicy(obs_dim, act_dim, config.hidden, config.policy_dropout)
        # Acting runs in float32 whatever the learner's precision: for the tens of cars of a
        # step, bf16's casts cost more than its matmuls save (60 cars on an AMX Xeon, 2 threads:
        # 0.55 ms a step in fp32 against 0.73 in bf16; docs/speed.md), and a checkpoint drives
        # the same on every CPU.
        self.net.compute_dtype = None
        self.generator = torch.Generator().manual_seed(seed)
        self.version = 0
        #: the critics that choose among candidates (a proposal run's), float32 like the net
        self.critics: QuantileCritics | None = None
        if config.proposes:
            self.critics = QuantileCritics(obs_dim, act_dim, config.hidden, config.n_quantiles, config.n_critics,
                                           config.critic_layer_norm).requires_grad_(False)

    @classmethod
    def from_checkpoint(cls, path: str | os.PathLike, seed: int = 0) -> "Policy":
        state = load_checkpoint(path)
        policy = cls(state["obs_dim"], state["act_dim"], QRSACConfig.from_dict(state["config"]), seed)
        # the acting policy (an EMA of the trained one, algo.policy_ema_tau) when the run kept one
        weights = dict(state.get("acting_policy") or state["policy"])
        if policy.critics is not None:
            weights.update({f"{CRITIC_PREFIX}{k}": v for k, v in state["critics"].items()})
        policy.load_weights(weights, version=int(state["counters"]["updates"]))
        return policy

    def frozen_copy(self) -> "Policy":
        """A copy with these weights (and critics) and version, for a driver that must not change
        while it drives (an eval)."""
        copy = Policy(self.obs_dim, self.act_dim, self.config)
        copy.net.load_state_dict(self.net.state_dict())
        if self.critics is not None:
            copy.critics.load_state_dict(self.critics.state_dict())
        copy.version = self.version
        return copy

    def load_weights(self, weights: dict[str, Any], version: int | None = None) -> None:
        """The policy's weights, and the critics' (keys ``critics.*``) where it holds critics;
        a policy without critics ignores theirs (an opponent snapshot drives as its actor)."""
        net = {k: v for k, v in weights.items() if not k.startswith(CRITIC_PREFIX)}
        self.net.load_state_dict(net)
        if self.critics is not None:
            n = len(CRITIC_PREFIX)
            critics = {k[n:]: v for k, v in weights.items() if k.startswith(CRITIC_PREFIX)}
            if critics:
                self.critics.load_state_dict(critics)
        if version is not None:
            self.version = version

    def on_teacher(self, teacher: np.ndarray, action: np.ndarray) -> np.ndarray:
        """A residual run's executed actions: ``clip(teacher + residual_scale * action)``, the
        policy's own action where a row has no teacher action (NaN); ``[B, A]`` in and out."""
        composed = proposal.residual_action(torch.as_tensor(np.asarray(teacher, np.float32)),
                                            torch.as_tensor(np.asarray(action, np.float32)), self.config.residual_scale)
        return composed.numpy()

    def choose(self, obs: np.ndarray, action: np.ndarray, proposals: np.ndarray | None,
               soft: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """The executed actions ``[B, A]`` and the chosen candidate per row ``[B]`` (0: the
        policy's ``action``; k: the k-th of ``proposals [B, P, A]``, NaN rows: none), by the
        critics' pessimistic value (``QRSACConfig.proposal_*``). ``soft`` draws with the
        configured temperature (training); else the hard choice (evals and races). Without
        critics or proposals, the policy's action everywhere."""
        action = np.asarray(action, np.float32)
        if self.critics is None or proposals is None or len(action) == 0:
            return action, np.zeros(len(action), np.int64)
        cfg = self.config
        with torch.no_grad():
            o = torch.as_tensor(np.asarray(obs, dtype=np.float32))
            cands, valid = proposal.fill_candidates(torch.as_tensor(action), torch.as_tensor(proposals))
            if not bool(valid[1:].any()):
                return action, np.zeros(len(action), np.int64)
            values = proposal.pessimistic_value(self.critics.candidates(o, cands), cfg.proposal_quantiles)
            index = proposal.choose(values, valid, cfg.proposal_margin, cfg.proposal_temperature if soft else 0.0,
                                    self.generator, cfg.proposal_actor)
            return proposal.take(cands, index).numpy(), index.numpy()

    def act_mixed(self, obs: np.ndarray, explore: np.ndarray) -> np.ndarray:
        """``[B, act_dim]`` actions: sampled in the rows where ``explore`` is set, the squashed
        mean in the others. Without dropout both come from one forward pass of all the rows
        (the rollout's step: training and eval cars together); with it, one pass each."""
        explore = np.asarray(explore, bool)
        if self.config.policy_dropout > 0:
            out = np.empty((len(obs), self.act_dim), np.float32)
            for rows, sampled in ((explore, True), (~explore, False)):
                if rows.any():
                    out[rows] = self.act(obs[rows], explore=sampled)
            return out
        with torch.no_grad():
            mean, log_std = self.net.distribution(torch.as_tensor(np.asarray(obs, dtype=np.float32)))
            action = torch.tanh(mean)
            if explore.any():
                rows = torch.as_tensor(explore)
                u, _ = self.net.perturb(mean[rows], log_std[rows], self.generator)  # no log-prob to act
                action[rows] = torch.tanh(u)
        return action.numpy()

    def act(self, obs: np.ndarray, explore: bool = True) -> np.ndarray:
        """``[B, act_dim]`` actions in [-1, 1]: sampled (dropout on, as in training) or exploit."""
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        with torch.no_grad():
            if explore:
                if not self.net.training:  # a mode switch walks every module: only when it changes
                    self.net.train()
                return self.net.sample(o, self.generator)[0].numpy()
            if self.net.training:
                self.net.eval()
            return self.net.exploit(o).numpy()
