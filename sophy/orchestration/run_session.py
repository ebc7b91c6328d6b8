"""One training run's pieces and bookkeeping, shared by the in-process and the Ray runners.

:class:`RunSpec` is the validated config as objects. :class:`RunSession` builds the track, the
task factory and the trainer, turns task reports into metrics, and decides epochs, checkpoints,
snapshots and the end of the run. The runners only move data: in-process they call the worker
and the trainer in turn; on Ray they are actors and the data goes through the object store.
Metrics leave through ``sink(metrics, step)``; the CLI wires it to MLflow.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sophy.agent.config import QRSACConfig
from sophy.agent.qr_sac import write_atomic
from sophy.core.errors import DivergenceError
from sophy.env.config import EnvConfig
from sophy.env.features import FeatureSpec
from sophy.env.rewards import RewardConfig
from sophy.learner.trainer import Trainer, TrainerConfig
from sophy.orchestration.config import ClusterConfig
from sophy.replay import ReplayConfig
from sophy.rollout.worker import RolloutWorker, TaskReport, merge_eval_metrics
from sophy.scenarios.opponents import OpponentsConfig, Population
from sophy.scenarios.spec import ScenarioMix
from sophy.scenarios.tasks import DEMO, EVAL, TaskFactory
from sophy.sim.car import CarParams
from sophy.sim.reference import reference_lap
from sophy.sim.track import Track

Sink = Callable[[dict[str, float], int], None]


@dataclass
class RunSpec:
    track: Track
    car: CarParams
    reward: RewardConfig
    mix: ScenarioMix
    algo: QRSACConfig
    replay: ReplayConfig
    trainer: TrainerConfig
    opponents: OpponentsConfig
    cluster: ClusterConfig
    env: EnvConfig
    run_dir: Path
    seed: int = 0
    resume: Path | None = None
    config: dict[str, Any] = field(default_factory=dict)


@dataclass
class RunResult:
    epochs: int
    updates: int
    car_steps: int
    wall_s: float
    best_lap_s: float
    reference_lap_s: float
    first_clean_lap_min: float | None
    checkpoint: Path | None
    stopped_by: str
    evals: list[dict] = field(default_factory=list)
    failure: str | None = None  # the reason when the run stopped itself (divergence)
    best_policy_lap_s: float = math.inf  # the best clean lap of a fully clean eval (checkpoints/best/)


def build_worker(spec: RunSpec, population: Population, worker_id: int) -> RolloutWorker:
    c = spec.cluster
    return RolloutWorker(
        worker_id, spec.track, spec.car, spec.reward, spec.env, spec.mix, population, spec.algo,
        c.worlds_per_worker, c.cars_per_world, ai_pace=tuple(spec.opponents.builtin_ai.pace),
        mistake_lookback_s=spec.trainer.mistake_lookback_s, warmup_speed_mph=tuple(spec.trainer.warmup_speed_mph),
        demo_pace=tuple(spec.trainer.demo_pace), teacher_pace=resolve_teacher(spec),
        teacher_clear_m=spec.trainer.teacher_clear_m,
        stuck_reset_s=spec.trainer.stuck_reset_s, eval_laps=spec.trainer.eval_laps,
        seed=spec.seed * 1000 + worker_id * 97,
    )


def resolve_teacher(spec: RunSpec) -> float | None:
    """The teacher's pace (``trainer.teacher_pace``, found once and written into the spec when
    null), or None without a teacher (``algo.teacher_weight == 0`` and no proposal)."""
    if not spec.algo.has_teacher:
        return None
    if spec.trainer.teacher_pace is None:
        from sophy.scenarios.teacher import fastest_clean_pace

        spec.trainer.teacher_pace = fastest_clean_pace(spec.track, spec.car).pace
    return spec.trainer.teacher_pace


def build_task_factory(spec: RunSpec, eval_time_limit_s: float) -> TaskFactory:
    t = spec.trainer
    return TaskFactory(
        spec.mix, t.eval_every_epochs, t.mistake_slots, t.mistake_share, eval_time_limit_s=eval_time_limit_s,
        max_task_s=t.max_task_s, seed=spec.seed, demo_task_share=t.demo_task_share if t.demo else 0.0,
        demo_until_epoch=t.demo_epochs(), eval_worlds=t.eval_worlds,
    )


class RunSession:
    def __init__(self, spec: RunSpec, sink: Sink | None = None, progress: Callable[[dict], None] | None = None,
                 build_trainer: bool = True):
        self.spec = spec
        self.sink = sink or (lambda metrics, step: None)
        self.progress = progress or (lambda state: None)
        spec.mix.check_sections(spec.track.section_names())
        self.ref = reference_lap(spec.track, spec.car)
        self.feature_spec = FeatureSpec.default(spec.env.features, spec.car)
        self.obs_dim = self.feature_spec.size
        # The Ray driver keeps no replay: only the learner actor builds the trainer.
        self.trainer = Trainer(self.obs_dim, spec.algo, spec.replay, spec.mix.shares, spec.trainer, spec.run_dir) if build_trainer else None
        laps = 1 + spec.trainer.eval_laps
        self.factory = build_task_factory(
            spec, spec.trainer.eval_time_limit_s or laps * self.ref.standing_lap_time_s * 1.25 + 10.0)
        self.population = Population(spec.opponents, self.obs_dim, spec.algo)
        self.t0 = time.perf_counter()
        self.best_lap_s = math.inf
        self.first_clean_lap_min: float | None = None
        self.evals: list[dict] = []
        self._eval_parts: dict[int, list[TaskReport]] = {}  # evals spanning worlds, until whole
        self.stop_requested: str | None = None
        self.failure: str | None = None  # why the run stopped itself (divergence), if it did
        self.last_checkpoint: Path | None = None
        #: the best clean lap of an eval that drove every car clean, whose weights are kept in
        #: ``checkpoints/best/`` (the run's best clean policy: a late wobble never costs it)
        self.best_policy_lap_s = math.inf
        self._clean_streak = 0  # evals in a row with every car clean (the hand-over's trigger)
        self._last_log_updates = 0
        self._last_log_time = time.perf_counter()
        self._last_log_car_steps = 0
        self._reward_sums: dict[str, float] = {}
        self._reward_n = 0
        # a proposal run's shares of the policy's actions since the last eval: acting (one per
        # training report) and in the target (the learner's counters at the last eval)
        self._acting_share: list[float] = []
        self._target_seen = (0, 0)
        self.rollout_timers: dict[str, float] = {}
        if spec.resume is not None and build_trainer:
            extra = self.trainer.restore(spec.resume)
            self.population.load_state(extra.get("population", {}))
            for p in extra.get("mistakes", []):
                self.factory.mistakes.add(p)
            self.best_lap_s = float(extra.get("best_lap_s", math.inf))
            self.best_policy_lap_s = float(extra.get("best_policy_lap_s", math.inf))
            self._clean_streak = int(extra.get("clean_streak", 0))
            self.factory.epoch = self.trainer.epoch
        elif spec.trainer.init_from and build_trainer:
            self.trainer.init_weights(spec.trainer.init_from)

    # ------------------------------------------------------------------ workers
    def add_data(self, transitions, car_steps: int) -> None:
        """Hand a chunk to the trainer; bad values stop the run (see :meth:`train`)."""
        if self.failure is None:
            try:
                self.trainer.add(transitions, car_steps)
            except DivergenceError as exc:
                self._diverged(exc)

    def train(self, max_updates: int | None = None) -> dict[str, Any]:
        """The owed updates. A DivergenceError stops the run: no update of the failing step
        lands, no further checkpoint is written, and the reason goes to the sink."""
        if self.failure is not None:
            return {"updates": 0, "epoch_ended": False}
        try:
            return self.trainer.train(max_updates)
        except DivergenceError as exc:
            self._diverged(exc)
            return {"updates": 0, "epoch_ended": False}

    def _diverged(self, exc: DivergenceError) -> None:
        self.failure = f"training diverged: {exc}"
        self.stop_requested = "diverged"
        self.sink({"train.diverged": 1.0}, self.trainer.learner.updates)

    def make_worker(self, worker_id: int) -> RolloutWorker:
        return build_worker(self.spec, self.population, worker_id)

    def next_task(self, worker_id: int):
        return self.factory.next_task(worker_id, self.spec.cluster.rollout_workers, self.trainer.ready())

    @property
    def wall_s(self) -> float:
        return self.trainer.wall_s_before + time.perf_counter() - self.t0

    # ------------------------------------------------------------------ reports
    def handle_reports(self, reports: list[TaskReport]) -> None:
        step = self.trainer.learner.updates
        for r in reports:
            if r.kind == EVAL:
                self._eval(r, step)
                for p in r.mistakes:
                    self.factory.mistakes.add(p)
            elif r.kind == DEMO:
                continue  # the built-in AI's rewards are not the agent's
            elif r.metrics:  # reward_* components, and acting_* shares of a proposal run
                if "acting_rl_share" in r.metrics:
                    self._acting_share.append(r.metrics["acting_rl_share"])
                for k, v in r.metrics.items():
                    self._reward_sums[k] = self._reward_sums.get(k, 0.0) + v
                self._reward_n += 1

    def _eval(self, r: TaskReport, step: int) -> None:
        if r.eval_parts > 1:
            parts = self._eval_parts.setdefault(r.eval_group, [])
            parts.append(r)
            if len(parts) < r.eval_parts:
                return
            del self._eval_parts[r.eval_group]
            r = dataclasses.replace(parts[0], metrics=merge_eval_metrics([p.metrics for p in parts]),
                                    policy_version=min(p.policy_version for p in parts))
        m = r.metrics
        ref = self.ref.lap_time_s
        best = m.get("best_lap_s", float("nan"))
        out = {f"eval/{k}": v for k, v in m.items() if np.isfinite(v)}
        if np.isfinite(best):
            out["eval/best_lap_ratio"] = best / ref
            if best < self.best_lap_s:
                self.best_lap_s = best
            if self.first_clean_lap_min is None:
                self.first_clean_lap_min = self.wall_s / 60.0
        if np.isfinite(self.best_lap_s):
            out["eval/best_lap_so_far_s"] = self.best_lap_s
            out["eval/best_lap_so_far_ratio"] = self.best_lap_s / ref
        out["eval/policy_version"] = float(r.policy_version)
        out["eval/minutes"] = self.wall_s / 60.0
        out["time/minutes"] = self.wall_s / 60.0
        out.update(self._after_eval(m, int(r.policy_version), step))
        self.sink(out, step)
        # "updates" when the report came in; "policy_updates" those of the weights that drove it
        self.evals.append({"minutes": self.wall_s / 60.0, "epoch": r.epoch, "updates": step,
                           "policy_updates": int(r.policy_version), **m, **self._shares_since_last_eval(),
                           "handover_at": None if self.trainer is None else self.trainer.learner.handover_at})

    def _shares_since_last_eval(self) -> dict[str, float]:
        """A proposal run's shares of the policy's actions since the eval before: among the
        training cars' choices, and among the target's rows with a teacher candidate."""
        if self.trainer is None or not self.spec.algo.proposes:
            return {}
        learner = self.trainer.learner
        proposed, rl = learner.target_proposed - self._target_seen[0], learner.target_rl - self._target_seen[1]
        self._target_seen = (learner.target_proposed, learner.target_rl)
        out = {"target_rl_share": rl / proposed if proposed else float("nan"),
               "acting_rl_share": float(np.mean(self._acting_share)) if self._acting_share else float("nan")}
        self._acting_share = []
        return out

    def _after_eval(self, m: dict[str, float], policy_updates: int, step: int) -> dict[str, float]:
        """What a finished eval decides: the best clean policy kept, and the teacher's hand-over
        begun once ``algo.teacher_handover_evals`` evals in a row drove every car clean. Returns
        metrics for the sink."""
        out: dict[str, float] = {}
        if self.trainer is None:
            return out
        clean = m.get("clean_share", 0.0) >= 1.0 and np.isfinite(m.get("best_lap_s", float("nan")))
        self._clean_streak = self._clean_streak + 1 if clean else 0
        if clean and m["best_lap_s"] < self.best_policy_lap_s and self._keep_best(m, policy_updates):
            self.best_policy_lap_s = m["best_lap_s"]
            out["eval/best_policy_updates"] = float(policy_updates)
        if np.isfinite(self.best_policy_lap_s):
            out["eval/best_policy_lap_s"] = self.best_policy_lap_s
        learner, k = self.trainer.learner, self.spec.algo.teacher_handover_evals
        if k > 0 and self.spec.algo.imitates and self._clean_streak >= k and learner.start_handover():
            out["train/handover_at"] = float(learner.handover_at)
        return out

    def _keep_best(self, m: dict[str, float], policy_updates: int) -> bool:
        """Copy the checkpoint of the weights that drove this eval to ``checkpoints/best/``
        (atomically), with the eval's figures beside it. False when that epoch has no checkpoint
        (``trainer.checkpoint_every_epochs`` > 1, or the weights of update 0)."""
        epoch_updates = self.spec.trainer.epoch_updates
        if policy_updates <= 0 or policy_updates % epoch_updates:
            return False
        ckpts = self.spec.run_dir / "checkpoints"
        source = ckpts / f"epoch_{policy_updates // epoch_updates:04d}" / "checkpoint.pt"
        if not source.is_file():
            return False
        best = ckpts / "best"
        write_atomic(source.read_bytes(), best / "checkpoint.pt")
        info = {"source": source.parent.name, "policy_updates": policy_updates,
                "best_lap_s": m["best_lap_s"], "best_lap_ratio": m["best_lap_s"] / self.ref.lap_time_s,
                "clean_share": m.get("clean_share"), "cars": m.get("cars")}
        write_atomic(json.dumps(info, indent=1).encode(), best / "eval.json")
        return True

    def add_timers(self, timers: dict[str, float]) -> None:
        for k, v in timers.items():
            self.rollout_timers[k] = self.rollout_timers.get(k, 0.0) + v

    # ------------------------------------------------------------------ learner side
    def log_training(self, force: bool = False) -> None:
        t = self.trainer
        updates = t.learner.updates
        if not force and updates - self._last_log_updates < self.spec.trainer.log_every_updates:
            return
        now = time.perf_counter()
        dt = max(now - self._last_log_time, 1e-9)
        out = {f"train/{k}": v for k, v in t.pop_metrics().items()}
        out["train/updates_per_s"] = (updates - self._last_log_updates) / dt
        out["rollout/car_steps_per_s"] = (t.car_steps - self._last_log_car_steps) / dt
        out["rollout/car_steps"] = float(t.car_steps)
        out["train/epoch"] = float(t.epoch)
        out["time/minutes"] = self.wall_s / 60.0
        if self._reward_n:
            out.update({(f"reward/{k.removeprefix('reward_')}" if k.startswith("reward") else f"rollout/{k}"): v / self._reward_n
                        for k, v in self._reward_sums.items()})
            self._reward_sums, self._reward_n = {}, 0
        for k, v in {**t.timers, **self.rollout_timers}.items():
            out[f"timers/{k}_s"] = v
        self.sink(out, updates)
        self._last_log_updates, self._last_log_time, self._last_log_car_steps = updates, now, t.car_steps
        self.progress(self.state())

    def state(self) -> dict[str, Any]:
        t = self.trainer
        return {
            "epoch": t.epoch, "updates": t.learner.updates, "car_steps": t.car_steps,
            "best_lap_s": self.best_lap_s, "reference_lap_s": self.ref.lap_time_s,
            "minutes": self.wall_s / 60.0, "replay": len(t.replay), "ready": t.ready(), "owed": t.owed,
        }

    def end_epoch(self) -> tuple[dict, bool]:
        """Bookkeeping after an epoch: checkpoint, snapshot, evals due. Returns (weights, snapshot?)."""
        t, cfg = self.trainer, self.spec.trainer
        self.factory.on_epoch(t.epoch)
        weights = t.learner.policy_weights()
        snapshot = t.epoch % max(1, self.spec.opponents.snapshots.every_epochs) == 0
        if snapshot:
            self.population.add_snapshot(t.epoch, weights)
        if t.epoch % cfg.checkpoint_every_epochs == 0:
            self.write_checkpoint()
        self.log_training(force=True)
        return weights, snapshot

    def write_checkpoint(self) -> Path | None:
        """The run's state as a checkpoint; never after a divergence (the last good one stays)."""
        if self.failure is not None:
            return self.last_checkpoint
        self.last_checkpoint = self.trainer.checkpoint({
            "wall_s": self.wall_s, "population": self.population.state(),
            "mistakes": list(self.factory.mistakes.points), "best_lap_s": self.best_lap_s,
            "best_policy_lap_s": self.best_policy_lap_s, "clean_streak": self._clean_streak,
            "config": self.spec.config, "track": self.spec.track.name, "car": self.spec.car.name,
            # the teacher's resolved pace: a proposal run's driver is rebuilt with it (scenarios/hybrid.py)
            "teacher_pace": self.spec.trainer.teacher_pace,
        })
        return self.last_checkpoint

    def should_stop(self) -> str | None:
        if self.stop_requested:
            return self.stop_requested
        cfg = self.spec.trainer
        if self.trainer.epoch >= cfg.max_epochs:
            return "max_epochs"
        if cfg.max_minutes > 0 and self.wall_s >= cfg.max_minutes * 60.0:
            return "max_minutes"
        return None

    def result(self, stopped_by: str) -> RunResult:
        t = self.trainer
        return RunResult(t.epoch, t.learner.updates, t.car_steps, self.wall_s, self.best_lap_s, self.ref.lap_time_s,
                         self.first_clean_lap_min, self.last_checkpoint or self._newest_checkpoint(), stopped_by,
                         self.evals, self.failure, self.best_policy_lap_s)

    def _newest_checkpoint(self) -> Path | None:
        latest = self.spec.run_dir / "checkpoints" / "latest" / "checkpoint.pt"
        return latest if latest.is_file() else None
