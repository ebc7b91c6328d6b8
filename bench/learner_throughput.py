"""Learner updates/s: our QR-SAC against sb3-contrib TQC at the same sizes and thread count,
in fp32 and in bf16 side by side, and the same learner inside a real ``sophy train``.

The CPU's bf16 units (``sophy.agent.precision.cpu_bf16_units``: ``amx``, ``avx512-bf16`` or
``none``) and its flags are printed with the figures. bf16 is measured in full only on AMX;
elsewhere torch emulates it, 50-80x slower than fp32, and the bench times a few updates only
(``bf16_emulated: true``) to show it.

TQC is set to match: same hidden layers, batch, 32 quantiles, 2 critics, no truncation
(``top_quantiles_to_drop_per_net=0``). The observation size is the race env's feature count.

In training: ``sophy train trainer.max_minutes=M`` for ``experiment=time_trial`` and for the
default racing mix, one after the other, each in a fresh runs folder under ``runs/bench/``. From
the run's MLflow history (``train.updates_per_s`` is logged every 100 updates with a timestamp)
the bench takes the updates per second over the last two thirds of the run (past the replay's
warm-up), the share of that wall time the learner spent in its update and in sampling, every
named timer over the same window in ms an update (``ms_per_update``: the update, sampling and
insertion, and the rollout's ``rollout_policy``, ``rollout_teacher``, ``rollout_env`` and
``rollout_write``), and the ratio to the standalone ``qr_sac`` figure, which it measures before
and after the trainings (their mean), so both sides see the same hour of the host.

Usage: ``python bench/learner_throughput.py [threads] [--in-training MINUTES (3; 0 skips)]
[overrides for both trainings...]``. Prints one JSON line last.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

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


def preset(name: str, precision: str = "auto") -> QRSACConfig:
    cfg = QRSACConfig.preset(name)
    cfg.precision = precision
    return cfg


def cpu_facts() -> dict:
    """The CPU's model, the bf16-relevant flags of /proc/cpuinfo, and torch's view of them."""
    from sophy.agent.precision import cpu_bf16_units

    model, flags = "", set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name") and not model:
                model = line.split(":", 1)[1].strip()
            if line.startswith("flags") and not flags:
                flags = set(line.split(":", 1)[1].split())
    except OSError:
        pass
    wanted = sorted(f for f in flags if f.startswith(("amx", "avx512")) or f in ("avx2", "fma"))
    return {"cpu": model, "cpu_flags": wanted, "bf16_units": cpu_bf16_units(),
            "torch": torch.__version__, "torch_cpu_capability": torch.backends.cpu.get_cpu_capability()}


def ours(cfg: QRSACConfig, dim: int, steps: int, rounds: int = 3) -> float:
    learner = QRSACLearner(dim, ACT_DIM, cfg)
    r = np.random.default_rng(0)
    b = cfg.batch_size
    batch = TransitionBatch(
        r.normal(size=(b, dim)).astype(np.float32), r.uniform(-1, 1, (b, ACT_DIM)).astype(np.float32),
        r.normal(size=(b, 1)).astype(np.float32), r.normal(size=(b, dim)).astype(np.float32),
        np.zeros((b, 1), np.float32), np.full((b, 1), cfg.gamma**cfg.n_step, np.float32))
    for _ in range(2):
        learner.update(batch)
    rates = []
    for _ in range(rounds):  # best of three: the host's noise only ever slows a run down
        t0 = time.perf_counter()
        for _ in range(steps):
            learner.update(batch)
        rates.append(steps / (time.perf_counter() - t0))
    return max(rates)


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
    rates = []
    for _ in range(3):  # best of three, as for ours
        t0 = time.perf_counter()
        model.train(gradient_steps=steps, batch_size=cfg.batch_size)
        rates.append(steps / (time.perf_counter() - t0))
    return max(rates)


TRAININGS = (("time_trial", ["experiment=time_trial"]), ("racing_mix", []))


def training_figures(runs: Path) -> dict:
    """Updates/s over the last two thirds of the run's ``train.updates_per_s`` history, and the
    learner's busy shares over the same window (from the cumulative named timers)."""
    from mlflow.tracking import MlflowClient

    client = MlflowClient(f"sqlite:///{runs / 'mlflow.db'}")
    (run,) = [r for e in client.search_experiments() for r in client.search_runs([e.experiment_id])]
    rid = run.info.run_id
    timers = sorted(k for k in run.data.metrics if k.startswith("timers."))
    hist = {key: sorted((m.timestamp, m.step, m.value) for m in client.get_metric_history(rid, key))
            for key in ("train.updates_per_s", *timers)}
    points = hist["train.updates_per_s"]
    a, b = points[len(points) // 3], points[-1]
    wall = (b[0] - a[0]) / 1000.0
    out = {"updates": int(b[1]), "window_s": round(wall, 1),
           "updates_per_s": round((b[1] - a[1]) / wall, 2)}
    for key, name in (("timers.learner_update_s", "update_share"), ("timers.replay_sample_s", "sample_share")):
        by_step = {step: value for _, step, value in hist[key]}
        if a[1] in by_step and b[1] in by_step:
            out[name] = round((by_step[b[1]] - by_step[a[1]]) / wall, 3)
    out["update_ms_in_training"] = round(1000 * out.get("update_share", 0.0) * wall / max(b[1] - a[1], 1), 2)
    # every named timer (the learner's and the rollout's: policy, teacher, env, write) in ms an update
    ms = {}
    for key in timers:
        by_step = {step: value for _, step, value in hist[key]}
        if a[1] in by_step and b[1] in by_step:
            ms[key.removeprefix("timers.").removesuffix("_s")] = round(1000 * (by_step[b[1]] - by_step[a[1]]) / max(b[1] - a[1], 1), 3)
    out["ms_per_update"] = ms
    out["params"] = {k: run.data.params.get(k) for k in ("cluster.colocated", "learner.threads", "learner.precision")}
    return out


def in_training(minutes: float, overrides: list[str]) -> dict:
    stamp = time.strftime("%Y-%m-%d_%H-%M-%S")
    out = {}
    for name, preset_overrides in TRAININGS:
        runs = ROOT / "runs" / "bench" / f"learner_{stamp}" / name
        cmd = [sys.executable, "-m", "sophy.cli.main", "train", *preset_overrides, f"trainer.max_minutes={minutes}", *overrides]
        proc = subprocess.run(cmd, env={**os.environ, "SOPHY_RUNS_DIR": str(runs)}, capture_output=True, text=True)
        if proc.returncode != 0:
            raise SystemExit(f"bench: {' '.join(cmd[3:])} failed: {proc.stderr.strip().splitlines()[-1:]}")
        out[name] = training_figures(runs)
        print(name, out[name], flush=True)
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("threads", nargs="?", type=int, default=2)
    parser.add_argument("--in-training", type=float, default=3.0, metavar="MINUTES")
    args, overrides = parser.parse_known_args()
    threads = args.threads
    torch.set_num_threads(threads)
    dim = obs_dim()
    facts = cpu_facts()
    amx = facts["bf16_units"] == "amx"
    out: dict = {"threads": threads, "obs_dim": dim, "act_dim": ACT_DIM, **facts, "bf16_emulated": not amx}
    print(facts, flush=True)
    for name, steps in (("qr_sac", 100), ("qr_sac_paper", 2)):
        fp32 = ours(preset(name, "fp32"), dim, steps)
        # emulated bf16 is 50-80x slower: one update of the CPU preset only to show it, and
        # none of the paper's (minutes an update)
        if amx:
            bf16 = ours(preset(name, "bf16"), dim, steps)
        else:
            bf16 = ours(preset(name, "bf16"), dim, 1, rounds=1) if name == "qr_sac" else None
        b = tqc(preset(name), dim, steps)
        best = max(fp32, bf16 or 0.0)  # what algo.precision=auto takes here
        out[f"{name}_fp32_updates_per_s"] = round(fp32, 2)
        out[f"{name}_bf16_updates_per_s"] = None if bf16 is None else round(bf16, 3)
        out[f"{name}_bf16_vs_fp32"] = None if bf16 is None else round(bf16 / fp32, 3)
        out[f"{name}_updates_per_s"] = round(best, 2)
        out[f"{name}_tqc_updates_per_s"] = None if b is None else round(b, 2)
        out[f"{name}_ratio_vs_tqc"] = None if b is None else round(best / b, 2)
        print(name, out, flush=True)
    out["goal_ratio_vs_tqc"] = 3.0
    out["goal_bf16_vs_fp32"] = 2.5
    out["goal_met"] = (out["qr_sac_ratio_vs_tqc"] is not None and out["qr_sac_ratio_vs_tqc"] >= 3.0
                       and out["qr_sac_bf16_vs_fp32"] >= 2.5)
    if args.in_training > 0:
        before = out["qr_sac_updates_per_s"]
        trainings = in_training(args.in_training, overrides)
        after = max(ours(preset("qr_sac", "fp32"), dim, 100), ours(preset("qr_sac", "bf16"), dim, 100) if amx else 0.0)
        standalone = (before + after) / 2
        out["in_training"] = {"minutes": args.in_training, "overrides": overrides,
                              "standalone_updates_per_s": [round(before, 2), round(after, 2)], **trainings}
        for name, fig in trainings.items():
            out[f"in_training_ratio_{name}"] = round(fig["updates_per_s"] / standalone, 3)
        out["in_training_goal"] = 0.8
    print(json.dumps(out))


if __name__ == "__main__":
    main()
