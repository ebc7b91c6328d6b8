"""The acting side of a trained agent: a policy network loaded from weights or a checkpoint.

Rollout workers and selection races hold one :class:`Policy` per agent kind and drive all of its
cars with one batched forward pass per step.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import torch

from sophy.agent.config import QRSACConfig
from sophy.agent.qr_sac import load_checkpoint
from sophy.agent.networks import SquashedGaussianPolicy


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

    @classmethod
    def from_checkpoint(cls, path: str | os.PathLike, seed: int = 0) -> "Policy":
        state = load_checkpoint(path)
        policy = cls(state["obs_dim"], state["act_dim"], QRSACConfig.from_dict(state["config"]), seed)
        # the acting policy (an EMA of the trained one, algo.policy_ema_tau) when the run kept one
        policy.load_weights(state.get("acting_policy") or state["policy"], version=int(state["counters"]["updates"]))
        return policy

    def load_weights(self, weights: dict[str, Any], version: int | None = None) -> None:
        self.net.load_state_dict(weights)
        if version is not None:
            self.version = version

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
