"""The training side: stratified replay plus the QR-SAC learner, run in epochs.

The trainer owns the replay tables (one per scenario) and the learner. Data arrives as chunks of
N-step transitions with the car-steps that produced them; updates are owed at one per
``car_steps_per_update`` collected car-steps once the replay holds its minimum fill (the
sample-to-insert ratio of the paper's rate limiter, counted in car-steps). An epoch is
``epoch_updates`` gradient steps; after each, the caller broadcasts the policy weights, and a
checkpoint (learner state, counters, population, mistake points, config) is written atomically
under ``<run_dir>/checkpoints/epoch_NNNN/`` and ``latest/``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sophy.agent.config import QRSACConfig
from sophy.agent.qr_sac import QRSACLearner, load_checkpoint, write_atomic
from sophy.core.batch import TransitionBatch
from sophy.core.errors import DivergenceError, SophyInputError
from sophy.replay import MultiTableReplay, ReplayConfig
from sophy.scenarios.tasks import DEMO_TABLE


@dataclass
class TrainerConfig:
    epoch_updates: int = 500
    max_epochs: int = 1000
    max_minutes: float = 30.0
    car_steps_per_update: float = 64.0
    chunk_steps: int = 25
    eval_every_epochs: int = 2
    #: Worlds one eval spans, ``cluster.cars_per_world`` cars each: a clean share of 20 cars has
    #: a standard error of about 0.11, of 40 about 0.08.
    eval_worlds: int = 1
    eval_laps: int = 1
    #: Eval task length; null: (1 + eval_laps) standing reference laps x 1.25 + 10 s.
    eval_time_limit_s: float | None = None
    checkpoint_every_epochs: int = 1
    warmup_speed_mph: list[float] = field(default_factory=lambda: [0.0, 60.0])
    mistake_slots: int = 8
    mistake_share: float = 0.1
    mistake_lookback_s: float = 2.0
    #: Caps every training task's time limit (s); null keeps each scenario's own (150 s base).
    max_task_s: float | None = None
    #: A training car off course or below 3 m/s this long restarts elsewhere (1v0 worlds), or
    #: ends its race task when every agent car of the world is stuck; 0 disables.
    stuck_reset_s: float = 5.0
    log_every_updates: int = 100
    #: Demonstration table (RLPD-style; 0 = off, the paper's pure-RL path): its share of every
    #: batch at the first update, decaying linearly to ``demo_floor`` over ``demo_decay_updates``.
    #: During the decay, ``demo_task_share`` of the tasks are 1v0 worlds driven by the built-in AI
    #: at a pace drawn from ``demo_pace`` (fractions of the reference speed), whose transitions
    #: fill it.
    demo_share: float = 0.0
    demo_decay_updates: int = 20000
    #: The demo table's share after the decay, for the rest of the run (its data stays valid: the
    #: built-in AI does not change); at most ``demo_share``, and nothing with ``demo_share=0``.
    #: Demo tasks still stop at the end of the decay.
    demo_floor: float = 0.0
    demo_task_share: float = 0.34
    demo_pace: list[float] = field(default_factory=lambda: [0.9, 1.0])
    #: The teacher's pace (algo.teacher_weight > 0), a fraction of the reference speed profile;
    #: None finds the AI's fastest clean pace for the track and car (sophy/scenarios/teacher.py).
    teacher_pace: float | None = None
    #: The teacher labels only the states of a car with no other car within this many metres
    #: along the track, ahead or behind (0: every state, traffic included): the built-in AI
    #: teaches the lap, and RL alone decides how to race a car nearby.
    teacher_clear_m: float = 0.0
    #: A warm start: a checkpoint (file or folder) whose networks and entropy temperature the
    #: learner starts from; optimisers, counters, replay and population start fresh.
    init_from: str | None = None

    def __post_init__(self) -> None:
        for key in ("epoch_updates", "max_epochs", "chunk_steps", "eval_every_epochs", "eval_worlds", "checkpoint_every_epochs", "log_every_updates"):
            if getattr(self, key) < 1:
                raise SophyInputError(f"trainer.{key} must be >= 1")
        if self.car_steps_per_update <= 0:
            raise SophyInputError("trainer.car_steps_per_update must be > 0")
        if self.max_minutes < 0:
            raise SophyInputError("trainer.max_minutes must be >= 0 (0: no limit)")
        if not 0 <= self.mistake_share <= 1:
            raise SophyInputError("trainer.mistake_share must be in [0, 1]")
        if not (0 <= self.demo_share < 1 and 0 <= self.demo_task_share <= 1 and self.demo_decay_updates >= 1):
            raise SophyInputError("trainer.demo_share must be in [0, 1), demo_task_share in [0, 1], demo_decay_updates >= 1")
        if not 0 <= self.demo_floor < 1:
            raise SophyInputError(f"trainer.demo_floor must be in [0, 1), got {self.demo_floor:g}")
        if len(self.demo_pace) != 2 or not 0.1 <= min(self.demo_pace) <= max(self.demo_pace) <= 1.05:
            raise SophyInputError("trainer.demo_pace must be [lo, hi] within [0.1, 1.05]")
        if self.teacher_clear_m < 0:
            raise SophyInputError(f"trainer.teacher_clear_m must be >= 0, got {self.teacher_clear_m:g}")
        if self.teacher_pace is not None and not 0.1 <= self.teacher_pace <= 1.05:
            raise SophyInputError(f"trainer.teacher_pace must be within [0.1, 1.05] or null, got {self.teacher_pace:g}")

    @property
    def demo(self) -> bool:
        return self.demo_share > 0

    def demo_epochs(self) -> int:
        """Epochs during which the demo table is sampled (and demo tasks are issued)."""
        return -(-self.demo_decay_updates // self.epoch_updates) if self.demo else 0

    def batch_shares(self, shares: dict[str, float], updates: int) -> dict[str, float]:
        """The tables' batch shares at ``updates``: the demo share decays linearly to
        ``demo_floor`` and the scenario tables keep their proportions in the rest."""
        if not self.demo:
            return dict(shares)
        floor = min(self.demo_floor, self.demo_share)
        demo = floor + (self.demo_share - floor) * max(0.0, 1.0 - updates / self.demo_decay_updates)
        total = sum(shares.values())
        return {**{k: (1.0 - demo) * v / total for k, v in shares.items()}, DEMO_TABLE: demo}


class Trainer:
    def __init__(self, obs_dim: int, algo: QRSACConfig, replay: ReplayConfig, shares: dict[str, float],
                 config: TrainerConfig, run_dir: str | Path):
        self.config = config
        self.learner = QRSACLearner(obs_dim, 2, algo)
        self.shares = dict(shares)
        tables = dict(shares)
        if config.demo:  # the demo table's capacity as if it kept its first share
            tables[DEMO_TABLE] = config.demo_share * sum(shares.values()) / (1 - config.demo_share)
        self.replay = MultiTableReplay(replay, tables, obs_dim, 2, algo.batch_size)
        # the demo rows of a batch matter only to the behaviour-cloning term
        cloning = config.demo and algo.bc_weight > 0
        self._demo_index = self.replay.sampler.names.index(DEMO_TABLE) if cloning else None
        # The ratio lives in the trainer (car-steps per update); the replay keeps only its min fill.
        self.run_dir = Path(run_dir)
        self.epoch = 0
        self.updates_in_epoch = 0
        self.car_steps = 0
        self.transitions = 0
        self.owed = 0.0
        self.wall_s_before = 0.0  # wall time of earlier sessions of a resumed run
        self._metric_sums: dict[str, float] = {}
        self._metric_count = 0
        self.timers = {"learner_update": 0.0, "replay_sample": 0.0, "replay_insert": 0.0}

    # ------------------------------------------------------------------ data
    def add(self, transitions: dict[str, TransitionBatch], car_steps: int) -> None:
        """Insert a chunk; a non-finite or exploding reward or observation raises
        DivergenceError before anything of the chunk enters the replay."""
        t0 = time.perf_counter()
        bound = self.learner.config.divergence_bound / self.learner.config.reward_scale
        for table, batch in transitions.items():
            for name in ("reward", "obs", "next_obs"):
                values = getattr(batch, name)
                if values.size and not (np.isfinite(values).all() and (name != "reward" or np.abs(values).max() <= bound)):
                    worst = values[~np.isfinite(values)] if not np.isfinite(values).all() else np.abs(values).max()
                    raise DivergenceError(f"{name} entering replay table {table!r} is {np.ravel(worst)[0]:.3g} (bound {bound:g})")
        for table, batch in transitions.items():
            self.replay.add(table, batch)
            self.transitions += len(batch)
        was_ready = self.ready()
        self.car_steps += int(car_steps)
        if was_ready:
            self.owed += car_steps / self.config.car_steps_per_update
        self.timers["replay_insert"] += time.perf_counter() - t0

    def ready(self) -> bool:
        return self.replay.ready()

    # ------------------------------------------------------------------ updates
    def train(self, max_updates: int | None = None) -> dict[str, Any]:
        """Run the owed updates (at most ``max_updates``, never past the epoch end).

        Returns the number of updates done, whether the epoch ended, and the mean metrics.
        """
        done = 0
        limit = int(self.owed) if max_updates is None else min(int(self.owed), max_updates)
        limit = min(limit, self.config.epoch_updates - self.updates_in_epoch)
        while done < limit and self.ready():
            if self.config.demo:
                self.replay.set_shares(self.config.batch_shares(self.shares, self.learner.updates))
            t0 = time.perf_counter()
            batch = self.replay.sample()
            t1 = time.perf_counter()
            demo_rows = None if self._demo_index is None else batch.table == self._demo_index
            metrics = self.learner.update(batch, demo_rows=demo_rows)
            t2 = time.perf_counter()
            self.timers["replay_sample"] += t1 - t0
            self.timers["learner_update"] += t2 - t1
            for k, v in metrics.items():
                self._metric_sums[k] = self._metric_sums.get(k, 0.0) + v
            self._metric_count += 1
            done += 1
        self.owed -= done
        self.updates_in_epoch += done
        epoch_ended = self.updates_in_epoch >= self.config.epoch_updates
        if epoch_ended:
            self.epoch += 1
            self.updates_in_epoch = 0
        return {"updates": done, "epoch_ended": epoch_ended}

    def pop_metrics(self) -> dict[str, float]:
        """Mean update metrics since the last call, plus the replay fill per table."""
        out = {k: v / self._metric_count for k, v in self._metric_sums.items()} if self._metric_count else {}
        self._metric_sums, self._metric_count = {}, 0
        for name, size in self.replay.fill().items():
            out[f"replay_size/{name}"] = float(size)
        for name, count in self.replay.last_batch_counts().items():
            out[f"replay_batch/{name}"] = float(count)
        return out

    # ------------------------------------------------------------------ checkpoints
    def checkpoint(self, extra: dict[str, Any]) -> Path:
        """Write ``epoch_NNNN/checkpoint.pt``, then ``latest/checkpoint.pt``, each by an atomic
        rename over the file: a reader (a resume, a run killed at any moment) finds either the
        previous whole checkpoint or the new one, never a gap or half a file."""
        ckpt_dir = self.run_dir / "checkpoints"
        path = ckpt_dir / f"epoch_{self.epoch:04d}" / "checkpoint.pt"
        state = {
            "epoch": self.epoch, "car_steps": self.car_steps, "transitions": self.transitions,
            "wall_s": extra.pop("wall_s", 0.0), **extra,
        }
        self.learner.save(path, extra=state)
        write_atomic(path.read_bytes(), ckpt_dir / "latest" / "checkpoint.pt")
        return path

    def init_weights(self, path: str | Path) -> None:
        """Start the learner from another run's networks (``trainer.init_from``), counters at 0."""
        state = load_checkpoint(path)
        check_warm_start(state, self.learner.obs_dim, self.learner.config, path)
        self.learner.load_weights(state)

    def restore(self, path: str | Path) -> dict[str, Any]:
        """Continue from a checkpoint: learner state and counters. Returns its ``extra``."""
        state = load_checkpoint(path)
        if state["obs_dim"] != self.learner.obs_dim:
            raise SophyInputError(f"{path}: the checkpoint sees {state['obs_dim']} features, this config {self.learner.obs_dim}")
        self.learner.load_state_dict(state)
        extra = dict(state.get("extra", {}))
        self.epoch = int(extra.get("epoch", 0))
        self.car_steps = int(extra.get("car_steps", 0))
        self.transitions = int(extra.get("transitions", 0))
        self.wall_s_before = float(extra.get("wall_s", 0.0))
        return extra


def check_warm_start(state: dict[str, Any], obs_dim: int, algo: QRSACConfig, path: str | Path) -> None:
    """Raise SophyInputError unless the checkpoint's networks fit this run's."""
    if state["obs_dim"] != obs_dim:
        raise SophyInputError(f"trainer.init_from: {path} sees {state['obs_dim']} features, this config {obs_dim}")
    theirs = QRSACConfig.from_dict(state["config"])
    for key in ("hidden", "n_critics", "n_quantiles", "critic_layer_norm"):
        if getattr(theirs, key) != getattr(algo, key):
            raise SophyInputError(f"trainer.init_from: {path} has algo.{key}={getattr(theirs, key)}, this config {getattr(algo, key)}")


def replay_positions(trainer: Trainer, progress: slice, bins: int = 60) -> dict[str, np.ndarray]:
    """Histogram of each table's transitions by lap fraction, read from the progress feature
    (standardised sin and cos of the lap phase: ``x * sqrt(3)`` on [-1, 1])."""
    return trainer.replay.phase_histogram(progress.start, progress.start + 1, bins)
