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
from sophy.agent.precision import compute_dtype, resolve_precision


class Policy:
    def __init__(self, obs_dim: int, act_dim: int, config: QRSACConfig, seed: int = 0):
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.config = config
        self.net = SquashedGaussianPolicy(obs_dim, act_dim, config.hidden, config.policy_dropout)
        # the forward's matmuls in bf16 only where the CPU has bf16 matrix units: a checkpoint
        # trained with a forced bf16 still drives at full speed (fp32) on a machine without them
        requested = "auto" if config.precision == "bf16" else config.precision
        self.net.compute_dtype = compute_dtype(resolve_precision(requested))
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
