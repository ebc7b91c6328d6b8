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

The hybrid (``algo.teacher_role=proposal algo.proposal_imitation=true``, the teacher proposing
and the critics choosing) is a third training, ``time_trial_hybrid``; the bench reports what its
extra passes cost against ``time_trial`` (ms an update, updates/s), and the standalone update
with a batch that carries the teacher's labels and candidates, hybrid off and on.

``--inprocess`` adds the time trial in one plain process (``cluster.runner=inprocess``, no
Ray), which prices the Ray actor around the same turns.

``--baseline DIR`` runs the ``time_trial`` training from another checkout too (``cwd`` and
``PYTHONPATH`` set to DIR, the same interpreter), in the same run: ``git worktree add
/tmp/b601 601b5ca`` then ``--baseline /tmp/b601``.

The matmul efficiency (on a host without AMX the fp32 update is bound by its matmuls): every
``mm``/``addmm``/``bmm``/``baddbmm`` that one update issues is recorded with its shapes, strides
and dtypes (a ``TorchDispatchMode``), then replayed alone on fresh tensors of the same layout.
Their FLOPs over the replay's time is the host's matmul rate at the update's own shapes; the same
FLOPs over the update's time is the update's rate; their ratio (``matmul_efficiency``) is the
share of the update spent in its matmuls. The same for TQC's ``train`` step beside it.

Usage: ``python bench/learner_throughput.py [threads] [--in-training MINUTES (3; 0 skips)]
[--baseline DIR] [--inprocess] [overrides for the trainings...]``. Prints one JSON line last.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import NamedTuple

import gymnasium as gym
import numpy as np
import torch
from torch.utils._python_dispatch import TorchDispatchMode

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


def fixed_batch(cfg: QRSACConfig, dim: int, labelled: bool = False) -> TransitionBatch:
    """A fixed batch of ``cfg``'s size; ``labelled``: the teacher's action in 2 rows of 3 and one
    candidate at every next state, as a hybrid's time-trial batch carries."""
    r = np.random.default_rng(0)
    b = cfg.batch_size
    batch = TransitionBatch(
        r.normal(size=(b, dim)).astype(np.float32), r.uniform(-1, 1, (b, ACT_DIM)).astype(np.float32),
        r.normal(size=(b, 1)).astype(np.float32), r.normal(size=(b, dim)).astype(np.float32),
        np.zeros((b, 1), np.float32), np.full((b, 1), cfg.gamma**cfg.n_step, np.float32))
    if not labelled:
        return batch
    teacher = r.uniform(-0.9, 0.9, (b, ACT_DIM)).astype(np.float32)
    teacher[::3] = np.nan
    return batch.with_fields(teacher_action=teacher,
                             next_proposals=r.uniform(-0.9, 0.9, (b, 1, ACT_DIM)).astype(np.float32))


def warm_learner(cfg: QRSACConfig, dim: int, batch: TransitionBatch) -> QRSACLearner:
    """A learner past its first two updates on ``batch`` (its optimiser state laid out)."""
    learner = QRSACLearner(dim, ACT_DIM, cfg)
    for _ in range(2):
        learner.update(batch)
    return learner


def ours(cfg: QRSACConfig, dim: int, steps: int, rounds: int = 3, batch: TransitionBatch | None = None) -> float:
    batch = fixed_batch(cfg, dim) if batch is None else batch
    learner = warm_learner(cfg, dim, batch)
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
    model = tqc_model(cfg, dim)
    if model is None:
        return None
    rates = []
    for _ in range(3):  # best of three, as for ours
        t0 = time.perf_counter()
        model.train(gradient_steps=steps, batch_size=cfg.batch_size)
        rates.append(steps / (time.perf_counter() - t0))
    return max(rates)


class Layout(NamedTuple):
    """A recorded tensor argument: enough to make a fresh one laid out the same."""

    shape: tuple
    stride: tuple
    dtype: torch.dtype

    def make(self) -> torch.Tensor:
        """A random tensor with exactly this shape and these strides (a transposed view stays one)."""
        size = 1 + sum((n - 1) * st for n, st in zip(self.shape, self.stride)) if all(self.shape) else 0
        return torch.randn(max(size, 1)).to(self.dtype).as_strided(self.shape, self.stride)


class MatmulRecord(TorchDispatchMode):
    """Records every matmul that runs under it: the op, and each argument's :class:`Layout` (or
    the value itself where it is not a tensor)."""

    OPS = {torch.ops.aten.mm.default, torch.ops.aten.addmm.default,
           torch.ops.aten.bmm.default, torch.ops.aten.baddbmm.default}

    def __init__(self):
        super().__init__()
        self.calls: list = []

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        if func in self.OPS:
            layout = [Layout(tuple(a.shape), a.stride(), a.dtype) if isinstance(a, torch.Tensor) else a for a in args]
            self.calls.append((func, layout, dict(kwargs)))
        return func(*args, **kwargs)


def matmul_flops(layout) -> int:
    """2 m k n (times the batch) for the product's two matrix operands (the last two)."""
    a, b = layout[-2], layout[-1]
    return 2 * int(np.prod(a.shape)) * int(b.shape[-1])


def replay_matmuls(calls, rounds: int = 5, repeats: int = 10) -> float:
    """Seconds for one pass over the recorded matmuls, alone (best of ``rounds``)."""
    made = [(func, [a.make() if isinstance(a, Layout) else a for a in layout], kwargs) for func, layout, kwargs in calls]
    for func, args, kwargs in made:
        func(*args, **kwargs)
    best = float("inf")
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(repeats):
            for func, args, kwargs in made:
                func(*args, **kwargs)
        best = min(best, (time.perf_counter() - t0) / repeats)
    return best


def efficiency(calls, update_s: float) -> dict:
    """The update's FLOPs in matmuls, their rate alone on this host, the update's, and the ratio."""
    flops = sum(matmul_flops(layout) for _, layout, _ in calls)
    alone = replay_matmuls(calls)
    return {"matmul_calls": len(calls), "gflop_per_update": round(flops / 1e9, 4),
            "host_matmul_gflops": round(flops / alone / 1e9, 1), "update_gflops": round(flops / update_s / 1e9, 1),
            "matmul_ms_alone": round(1000 * alone, 2), "update_ms": round(1000 * update_s, 2),
            "matmul_efficiency": round(alone / update_s, 3)}


def ours_matmuls(cfg: QRSACConfig, dim: int) -> list:
    batch = fixed_batch(cfg, dim)
    learner = warm_learner(cfg, dim, batch)
    with MatmulRecord() as rec:
        learner.update(batch)
    return rec.calls


def tqc_model(cfg: QRSACConfig, dim: int):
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
    return model


def matmul_efficiency(cfg: QRSACConfig, dim: int, ours_rate: float, tqc_rate: float | None) -> dict:
    """:func:`efficiency` for our update and, where sb3-contrib is installed, TQC's."""
    out = {"qr_sac": efficiency(ours_matmuls(cfg, dim), 1.0 / ours_rate)}
    model = tqc_model(cfg, dim) if tqc_rate else None
    if model is not None:
        with MatmulRecord() as rec:
            model.train(gradient_steps=1, batch_size=cfg.batch_size)
        out["tqc"] = efficiency(rec.calls, 1.0 / tqc_rate)
    out["goal"] = 0.85
    return out


HYBRID = ["algo.teacher_role=proposal", "algo.proposal_imitation=true"]
TRAININGS = (("time_trial", ["experiment=time_trial"]), ("time_trial_hybrid", ["experiment=time_trial", *HYBRID]),
             ("racing_mix", []))


def _metric_names(keys) -> tuple[str, list[str]]:
    """The updates/s history's name and the timers' (``train.``/``timers.`` now; ``train/`` and
    ``timers/`` in older checkouts, which ``--baseline`` may run)."""
    rate = next(k for k in ("train.updates_per_s", "train/updates_per_s") if k in keys)
    return rate, sorted(k for k in keys if k.startswith(("timers.", "timers/")))


def training_figures(runs: Path) -> dict:
    """Updates/s over the last two thirds of the run's ``train.updates_per_s`` history, and the
    learner's busy shares over the same window (from the cumulative named timers)."""
    from mlflow.tracking import MlflowClient

    client = MlflowClient(f"sqlite:///{runs / 'mlflow.db'}")
    (run,) = [r for e in client.search_experiments() for r in client.search_runs([e.experiment_id])]
    rid = run.info.run_id
    rate, timers = _metric_names(run.data.metrics)
    hist = {key: sorted((m.timestamp, m.step, m.value) for m in client.get_metric_history(rid, key))
            for key in (rate, *timers)}
    points = hist[rate]
    a, b = points[len(points) // 3], points[-1]
    wall = (b[0] - a[0]) / 1000.0
    out = {"updates": int(b[1]), "window_s": round(wall, 1),
           "updates_per_s": round((b[1] - a[1]) / wall, 2)}
    # every named timer (the learner's and the rollout's: policy, teacher, env, write) in ms an update
    ms = {}
    for key in timers:
        by_step = {step: value for _, step, value in hist[key]}
        if a[1] in by_step and b[1] in by_step:
            ms[key[len("timers."):].removesuffix("_s")] = round(1000 * (by_step[b[1]] - by_step[a[1]]) / max(b[1] - a[1], 1), 3)
    for name, share in (("learner_update", "update_share"), ("replay_sample", "sample_share")):
        if name in ms:
            out[share] = round(ms[name] / 1000 * (b[1] - a[1]) / wall, 3)
    out["update_ms_in_training"] = ms.get("learner_update")
    out["ms_per_update"] = ms
    out["params"] = {k: run.data.params.get(k) for k in ("cluster.colocated", "learner.threads", "learner.precision")}
    return out


def train_once(name: str, cmd_overrides: list[str], runs: Path, checkout: Path | None = None) -> dict:
    """One ``sophy train`` in a fresh runs folder (from ``checkout`` when given) and its figures."""
    cmd = [sys.executable, "-m", "sophy.cli.main", "train", *cmd_overrides]
    env = {**os.environ, "SOPHY_RUNS_DIR": str(runs)}
    if checkout is not None:
        env["PYTHONPATH"] = str(checkout)
    proc = subprocess.run(cmd, env=env, cwd=checkout, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"bench: {name}: {' '.join(cmd[3:])} failed: {proc.stderr.strip().splitlines()[-1:]}")
    fig = training_figures(runs)
    print(name, fig, flush=True)
    return fig


def in_training(minutes: float, overrides: list[str], baseline: Path | None, inprocess: bool = False) -> dict:
    stamp = time.strftime("%Y-%m-%d_%H-%M-%S")
    root = ROOT / "runs" / "bench" / f"learner_{stamp}"
    out = {}
    extra = (("time_trial_inprocess", ["experiment=time_trial", "cluster.runner=inprocess"]),) if inprocess else ()
    for name, preset_overrides in (*TRAININGS, *extra):
        out[name] = train_once(name, [*preset_overrides, f"trainer.max_minutes={minutes}", *overrides], root / name)
    if baseline is not None:
        commit = subprocess.run(["git", "-C", str(baseline), "rev-parse", "--short", "HEAD"],
                                capture_output=True, text=True).stdout.strip()
        fig = train_once("baseline", ["experiment=time_trial", f"trainer.max_minutes={minutes}", *overrides],
                         root / "baseline_time_trial", checkout=baseline)
        out["baseline_time_trial"] = {"checkout": str(baseline), "commit": commit, **fig}
    return out


def hybrid_cost(trainings: dict, standalone: dict) -> dict:
    """What the proposal's extra passes cost: in training (time_trial_hybrid against time_trial)
    and in the update alone (the labelled batch, hybrid on against off)."""
    off, on = trainings["time_trial"], trainings["time_trial_hybrid"]
    return {"in_training_updates_per_s": [off["updates_per_s"], on["updates_per_s"]],
            "in_training_rate_ratio": round(on["updates_per_s"] / off["updates_per_s"], 3),
            "in_training_update_ms": [off["update_ms_in_training"], on["update_ms_in_training"]],
            "in_training_extra_ms_per_update": round(1000 / on["updates_per_s"] - 1000 / off["updates_per_s"], 2),
            "standalone_update_ms": [round(1000 / standalone["off"], 2), round(1000 / standalone["on"], 2)]}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("threads", nargs="?", type=int, default=2)
    parser.add_argument("--in-training", type=float, default=3.0, metavar="MINUTES")
    parser.add_argument("--inprocess", action="store_true",
                        help="also the time trial with cluster.runner=inprocess (the Ray actor's cost)")
    parser.add_argument("--baseline", type=Path, default=None, metavar="DIR",
                        help="another checkout whose time_trial training runs in the same hour")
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
        if name == "qr_sac":  # the fp32 update against the host's matmuls at its shapes, TQC's beside it
            out["matmul_efficiency_fp32"] = matmul_efficiency(preset(name, "fp32"), dim, fp32, b)
        print(name, out, flush=True)
    out["goal_ratio_vs_tqc"] = 3.0
    out["goal_bf16_vs_fp32"] = 2.5
    out["goal_met"] = (out["qr_sac_ratio_vs_tqc"] is not None and out["qr_sac_ratio_vs_tqc"] >= 3.0
                       and out["qr_sac_bf16_vs_fp32"] >= 2.5)
    labelled = fixed_batch(preset("qr_sac"), dim, labelled=True)
    hybrid = preset("qr_sac")
    hybrid.teacher_role, hybrid.proposal_imitation = "proposal", True
    standalone_hybrid = {"off": ours(preset("qr_sac"), dim, 50, batch=labelled), "on": ours(hybrid, dim, 50, batch=labelled)}
    out["hybrid_standalone_updates_per_s"] = {k: round(v, 2) for k, v in standalone_hybrid.items()}
    if args.in_training > 0:
        before = out["qr_sac_updates_per_s"]
        trainings = in_training(args.in_training, overrides, args.baseline, args.inprocess)
        after = max(ours(preset("qr_sac", "fp32"), dim, 100), ours(preset("qr_sac", "bf16"), dim, 100) if amx else 0.0)
        standalone = (before + after) / 2
        out["in_training"] = {"minutes": args.in_training, "overrides": overrides,
                              "standalone_updates_per_s": [round(before, 2), round(after, 2)], **trainings}
        for name, fig in trainings.items():
            out[f"in_training_ratio_{name}"] = round(fig["updates_per_s"] / standalone, 3)
        out["in_training_goal"] = 0.8
        out["hybrid_cost"] = hybrid_cost(trainings, standalone_hybrid)
        if "baseline_time_trial" in trainings:
            out["time_trial_vs_baseline"] = round(trainings["time_trial"]["updates_per_s"]
                                                  / trainings["baseline_time_trial"]["updates_per_s"], 3)
            out["time_trial_vs_baseline_goal"] = 2.0
    print(json.dumps(out))


if __name__ == "__main__":
    main()
