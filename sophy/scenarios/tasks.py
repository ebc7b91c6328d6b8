"""The task factory: what each world of each rollout worker does next.

In order (docs/paper.md §6):

1. **warm-up** while the replay is below its minimum fill: 20 cars per world over the whole lap,
   0-60 mph with jitter, uniformly random actions;
2. **eval** when one is due (every ``eval_every_epochs`` epochs): exploit actions, no training
   data; with two or more workers, worker 0 takes the evals and trains only when none is due.
   An eval spans ``eval_worlds`` worlds (one task each, the same group number and opponents),
   which the session merges into one report;
3. **demo** with probability ``demo_task_share`` while the demonstration phase lasts (epochs
   below ``demo_until_epoch``, warm-up included): the built-in AI drives a 1v0 world and its
   transitions go to the ``demo`` replay table (RLPD-style symmetric sampling; off by default);
4. **mistake** with probability ``mistake_share`` once launch points exist: agent cars launched
   from states recorded shortly before a loss of control in an eval;
5. otherwise a **scenario** drawn by its share.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from sophy.scenarios.spec import ScenarioMix

WARMUP, EVAL, MISTAKE, TRAIN, DEMO = "warmup", "eval", "mistake", "train", "demo"
DEMO_TABLE = "demo"
DEMO_TASK_S = 150.0


@dataclass
class Task:
    kind: str
    scenario: str  # the replay table the data goes to ("" for eval)
    seed: int
    time_limit_s: float
    distance_limit_m: float | None = None
    epoch: int = 0
    eval_opponents: int = 0
    points: list[dict] = field(default_factory=list)
    eval_group: int = 0  # which eval this world's task is part of (1, 2, ...)
    eval_parts: int = 1  # how many worlds that eval spans


class MistakeMemory:
    """A bounded set of launch points; the oldest go first when the slots are full."""

    def __init__(self, slots: int):
        self.points: deque[dict] = deque(maxlen=max(0, slots))

    def add(self, point: dict) -> None:
        if self.points.maxlen:
            self.points.append(dict(point))

    def sample(self, k: int, rng: np.random.Generator) -> list[dict]:
        if not self.points:
            return []
        idx = rng.integers(len(self.points), size=k)
        return [self.points[i] for i in idx]

    def __len__(self) -> int:
        return len(self.points)


class TaskFactory:
    def __init__(
        self,
        mix: ScenarioMix,
        eval_every_epochs: int = 2,
        mistake_slots: int = 8,
        mistake_share: float = 0.1,
        eval_time_limit_s: float = 150.0,
        warmup_time_limit_s: float = 20.0,
        mistake_table: str | None = None,
        max_task_s: float | None = None,
        seed: int = 0,
        demo_task_share: float = 0.0,
        demo_until_epoch: int = 0,
        eval_worlds: int = 1,
    ):
        self.eval_worlds = max(1, int(eval_worlds))
        self._eval_opponents = 0
        self.demo_task_share = float(demo_task_share)
        self.demo_until_epoch = int(demo_until_epoch)
        self.max_task_s = max_task_s
        self.mix = mix
        self.names = [s.name for s in mix.scenarios]
        shares = np.array([s.share for s in mix.scenarios], float)
        self.probs = shares / shares.sum()
        self.eval_every = max(1, int(eval_every_epochs))
        self.mistakes = MistakeMemory(mistake_slots)
        self.mistake_share = float(mistake_share)
        self.eval_time_limit_s = eval_time_limit_s
        self.warmup_time_limit_s = warmup_time_limit_s
        # Mistake-learning data goes to the table of the most general scenario (the first one).
        self.mistake_table = mistake_table or self.names[0]
        self.rng = np.random.default_rng(seed)
        self.evals_due = 0
        self.evals_issued = 0
        self.epoch = 0
        self.race_eval = any(s.opponents > 0 for s in mix.scenarios)
        self.counts: dict[str, int] = {}

    def on_epoch(self, epoch: int) -> None:
        self.epoch = epoch
        if epoch % self.eval_every == 0 and self.evals_due == 0:
            # at most one eval waits: a backlog would only run late evals back to back and
            # starve a small cluster's training worlds (one world evaluated without end); an
            # eval whose worlds are not all issued yet keeps its group
            self.evals_due = self.eval_worlds

    def next_task(self, worker_id: int, n_workers: int, replay_ready: bool) -> Task:
        seed = int(self.rng.integers(2**31))
        if self.demo_active and self.rng.uniform() < self.demo_task_share and (not replay_ready or not self.evals_due):
            limit = DEMO_TASK_S if self.max_task_s is None else min(DEMO_TASK_S, self.max_task_s)
            return self._count(Task(DEMO, DEMO_TABLE, seed, limit, epoch=self.epoch))
        if not replay_ready:
            return self._count(Task(WARMUP, self.names[0], seed, self.warmup_time_limit_s, epoch=self.epoch))
        evaluator = n_workers == 1 or worker_id == 0
        if evaluator and self.evals_due > 0:
            if self.evals_due == self.eval_worlds:  # the first world of a new eval
                self.evals_issued += 1
                self._eval_opponents = 3 if (self.race_eval and self.evals_issued % 2 == 0) else 0
            self.evals_due -= 1
            return self._count(Task(EVAL, "", seed, self.eval_time_limit_s, epoch=self.epoch,
                                    eval_opponents=self._eval_opponents, eval_group=self.evals_issued,
                                    eval_parts=self.eval_worlds))
        if len(self.mistakes) and self.rng.uniform() < self.mistake_share:
            points = self.mistakes.sample(20, self.rng)
            return self._count(Task(MISTAKE, self.mistake_table, seed, 15.0, epoch=self.epoch, points=points))
        spec = self.mix.scenarios[int(self.rng.choice(len(self.names), p=self.probs))]
        limit = spec.time_limit_s if self.max_task_s is None else min(spec.time_limit_s, self.max_task_s)
        return self._count(Task(TRAIN, spec.name, seed, limit, spec.distance_limit_m, epoch=self.epoch))

    @property
    def demo_active(self) -> bool:
        return self.demo_task_share > 0 and self.epoch < self.demo_until_epoch

    def _count(self, task: Task) -> Task:
        key = task.kind if task.kind != TRAIN else task.scenario
        self.counts[key] = self.counts.get(key, 0) + 1
        return task
