"""Where the training runs: in-process or on Ray, and how many actors of what size."""

from __future__ import annotations

from dataclasses import dataclass

from sophy.core.errors import SophyInputError

RUNNERS = ("ray", "inprocess")


@dataclass
class ClusterConfig:
    runner: str = "ray"
    address: str | None = None
    num_cpus: float | None = 2
    rollout_workers: int = 1
    worlds_per_worker: int = 3
    cars_per_world: int = 20
    cpus_per_worker: float = 1.0
    cpus_learner: float = 1.0
    max_restarts: int = 3
    #: Niceness added to each rollout actor. The learner's intra-op threads wait for each other at
    #: every op, so a rollout that takes one of their cores stalls both; a nicer rollout runs in
    #: what the learner leaves, and the replay ratio (car-steps per update) keeps the two in step.
    rollout_niceness: int = 0
    #: Ray only: the learner actor runs the rollout workers itself, in turns with its updates,
    #: on all their CPUs together (no rollout actors); false: rollout actors beside the learner.
    #: ``auto`` (``cli/schema.py:resolve_colocate``): turns on a local cluster of at most 2 CPUs
    #: where the learner's matmuls are fp32 (its second thread pays there: 50.1 against 41.8
    #: updates/s in training), actors where they are bf16 on AMX (57.1 against 50.6, the
    #: learner on one thread; docs/speed.md).
    colocate: bool | str = False
    #: CPUs of one sweep job under ``hydra/launcher=sophy_ray`` (the job runs in-process in them).
    job_cpus: float = 1.0

    def __post_init__(self) -> None:
        if self.runner not in RUNNERS:
            raise SophyInputError(f"cluster.runner must be one of {', '.join(RUNNERS)}, got {self.runner!r}")
        if self.rollout_workers < 1 or self.worlds_per_worker < 1:
            raise SophyInputError("cluster.rollout_workers and cluster.worlds_per_worker must be >= 1")
        if not 1 <= self.cars_per_world <= 20:
            raise SophyInputError("cluster.cars_per_world must be in 1..20 (the game's limit)")
        if self.cpus_per_worker < 0 or self.cpus_learner < 0:
            raise SophyInputError("cluster CPUs must be >= 0")
        if not 0 <= self.rollout_niceness <= 19:
            raise SophyInputError(f"cluster.rollout_niceness must be in 0..19, got {self.rollout_niceness}")
        if isinstance(self.colocate, str) and self.colocate != "auto":
            raise SophyInputError(f"cluster.colocate must be true, false or auto, got {self.colocate!r}")
        if self.job_cpus <= 0:
            raise SophyInputError(f"cluster.job_cpus must be > 0, got {self.job_cpus:g}")
        if self.num_cpus is not None and self.num_cpus <= 0:
            raise SophyInputError(f"cluster.num_cpus must be > 0 (or null on a joined cluster), got {self.num_cpus}")
        need = self.cpus_learner + self.rollout_workers * self.cpus_per_worker
        if self.runner == "ray" and not self.address and self.num_cpus is not None and need > self.num_cpus:
            raise SophyInputError(
                f"cluster: the learner and {self.rollout_workers} rollout worker(s) need {need:g} CPUs, "
                f"cluster.num_cpus is {self.num_cpus:g}")
