"""Learner updates/s: our QR-SAC against sb3-contrib TQC at the same sizes and thread count.

TQC is set to match: same hidden layers, batch, 32 quantiles, 2 critics, no truncation
(``top_quantiles_to_drop_per_net=0``). The observation size is the race env's feature count.
Usage: ``python bench/learner_throughput.py [threads]``. Prints one JSON line last.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sophy.agent.config import QRSACConfig  # noqa: E402
from sophy.agent.qr_sac import QRSACLearner  # noqa: E402
from sophy.core.batch import TransitionBatch  # noqa: E402

ACT_DIM = 2


def obs_dim() -> int:
    try:
        from sophy.env.features import FeatureSpec

        return FeatureSpec.default().size
    except ImportError:
        return 640


def preset(name: str) -> QRSACConfig:
    return QRSACConfig.preset(name)


def ours(cfg: QRSACConfig, dim: int, steps: int) -> float:
    learner = QRSACLearner(dim, ACT_DIM, cfg)
    r = np.random.default_rng(0)
    b = cfg.batch_size
    batch = TransitionBatch(
        r.normal(size=(b, dim)).astype(np.float32), r.uniform(-1, 1, (b, ACT_DIM)).astype(np.float32),
        r.normal(size=(b, 1)).astype(np.float32), r.normal(size=(b, dim)).astype(np.float32),
        np.zeros((b, 1), np.float32), np.full((b, 1), cfg.gamma**cfg.n_step, np.float32))
    for _ in range(2):
        learner.update(batch)
    t0 = time.perf_counter()
    for _ in range(steps):
        learner.update(batch)
    return steps / (time.perf_counter() - t0)


class BoxEnv(gym.Env):
    def __init__(self, dim: int):
        self.observation_space = gym.spaces.Box(-5, 5, (dim,), np.float32)
        self.action_space = gym.spaces.Box(-1, 1, (ACT_DIM,), np.float32)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, False, False, {}


def tqc(cfg: QRSACConfig, dim: int, steps: int) -> float | None:
    try:
        from sb3_contrib import TQC
    except ImportError:
        return None
    model = TQC(
        "MlpPolicy", BoxEnv(dim), batch_size=cfg.batch_size, learning_starts=cfg.batch_size, device="cpu",
        top_quantiles_to_drop_per_net=0, gamma=cfg.gamma, tau=cfg.tau, verbose=0,
        policy_kwargs=dict(net_arch=list(cfg.hidden), n_quantiles=cfg.n_quantiles, n_critics=cfg.n_critics),
    )
    model.learn(cfg.batch_size + 10)
    model.train(gradient_steps=2, batch_size=cfg.batch_size)
    t0 = time.perf_counter()
    model.train(gradient_steps=steps, batch_size=cfg.batch_size)
    return steps / (time.perf_counter() - t0)


def main() -> None:
    threads = int(sys.argv[1]) if len(sys.argv) > 1 else 2
    torch.set_num_threads(threads)
    dim = obs_dim()
    out: dict = {"threads": threads, "obs_dim": dim, "act_dim": ACT_DIM}
    for name, steps in (("qr_sac", 200), ("qr_sac_paper", 3)):
        cfg = preset(name)
        a = ours(cfg, dim, steps)
        b = tqc(cfg, dim, steps)
        out[f"{name}_updates_per_s"] = round(a, 2)
        out[f"{name}_tqc_updates_per_s"] = None if b is None else round(b, 2)
        out[f"{name}_ratio_vs_tqc"] = None if b is None else round(a / b, 2)
        print(name, out, flush=True)
    out["goal_ratio"] = 1.3
    out["goal_met"] = out["qr_sac_ratio_vs_tqc"] is not None and out["qr_sac_ratio_vs_tqc"] >= 1.3
    print(json.dumps(out))


if __name__ == "__main__":
    main()
