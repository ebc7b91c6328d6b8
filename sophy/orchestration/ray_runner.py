"""The Ray adapter: a task server, N restartable rollout workers and a learner that holds the replay.

- ``TaskServerActor`` wraps the :class:`TaskFactory`: workers ask it for a task whenever one of
  their worlds finishes; the driver tells it when the replay is ready and when an epoch ends.
- ``LearnerActor`` wraps a :class:`RunSession` (trainer, replay, population, bookkeeping) and
  logs to MLflow itself. Workers push their chunks of N-step transitions straight to it.
- ``RolloutActor`` wraps a :class:`RolloutWorker`; with two or more workers, worker 0 takes the
  evals. Workers restart up to ``cluster.max_restarts`` times; the driver then resends weights.
- With ``cluster.colocate`` (on 2 cores where the learner runs in fp32) there are no rollout
  actors nor task server: the learner actor holds the workers and runs them in turn with its
  updates (``inprocess.Turns``), on every CPU the cluster gives it. The driver only asks it for
  a second of rounds at a time.

Parameters go through the object store: after each epoch the driver puts one reference to the
new weights and hands it to every worker. Every actor declares its CPUs.
"""

from __future__ import annotations

import os
import time
import uuid
from collections.abc import Callable
from typing import Any

import ray
from ray.exceptions import RayActorError

from sophy.core.errors import SophyInputError
from sophy.orchestration.inprocess import Turns
from sophy.orchestration.run_session import RunResult, RunSession, RunSpec, build_task_factory, build_worker

TRAIN_BATCH = 25  # updates per learner call, so pushed data interleaves with training
MAX_OWED = 4 * TRAIN_BATCH  # workers wait while the learner owes more updates than this


class _NullSink:
    def __call__(self, metrics, step):
        pass

    def flush(self):
        pass


@ray.remote
class TaskServerActor:
    def __init__(self, spec: RunSpec, eval_time_limit_s: float):
        self._spec = spec
        self.factory = build_task_factory(spec, eval_time_limit_s)
        self.n_workers = spec.cluster.rollout_workers
        self.ready = False

    def next_task(self, worker_id: int):
        return self.factory.next_task(worker_id, self.n_workers, self.ready)

    def spec(self) -> RunSpec:
        """The run's spec, for a rollout actor's constructor (a first start or a restart)."""
        return self._spec

    def set_ready(self, ready: bool) -> None:
        self.ready = bool(ready)

    def on_epoch(self, epoch: int) -> None:
        self.factory.on_epoch(epoch)

    def add_mistakes(self, points: list[dict]) -> None:
        for p in points:
            self.factory.mistakes.add(p)


@ray.remote
class LearnerActor:
    def __init__(self, spec: RunSpec, sink_factory: Callable[[], Any] | None, task_server):
        # The learner's torch threads are algo.threads (QRSACLearner sets them).
        sink = sink_factory() if sink_factory is not None else _NullSink()
        self.sink = sink
        self.session = RunSession(spec, sink)
        self.task_server = task_server
        self._turns: Turns | None = None  # cluster.colocate: the workers live here

    def eval_time_limit_s(self) -> float:
        return self.session.factory.eval_time_limit_s

    def add_chunk(self, transitions, car_steps: int, reports, timers) -> None:
        self.session.add_data(transitions, car_steps)
        self.session.handle_reports(reports)
        self.session.add_timers(timers)
        points = [p for r in reports for p in r.mistakes]
        if points:
            self.task_server.add_mistakes.remote(points)

    def train(self, max_updates: int) -> dict:
        out = self.session.train(max_updates)
        if out["updates"] == 0:
            time.sleep(0.05)  # nothing owed yet: let the workers push data
        snapshot = False
        if out["epoch_ended"]:
            _, snapshot = self.session.end_epoch()
        else:
            self.session.log_training()
        return {**out, "snapshot": snapshot, "state": self.session.state(), "stop": self.session.should_stop()}

    def take_turns(self, seconds: float) -> dict:
        """``cluster.colocate``: rounds of collect-then-train with this actor's own workers for
        about ``seconds``; the state for the driver's progress line and the stop reason."""
        if self._turns is None:
            self._turns = Turns(self.session)
        stop = self._turns.run_for(seconds)
        return {"state": self.session.state(), "stop": stop}

    def weights(self) -> dict:
        return self.session.trainer.learner.policy_weights()

    def acting_weights(self) -> tuple[dict, int]:
        """The acting policy's weights and their version (the update count), for a rollout
        actor's constructor."""
        return self.weights(), self.session.trainer.learner.updates

    def finish(self, stopped_by: str) -> RunResult:
        self.session.write_checkpoint()
        self.session.log_training(force=True)
        self.sink.flush()
        return self.session.result(stopped_by)

    def replay_positions(self):
        from sophy.learner.trainer import replay_positions

        return replay_positions(self.session.trainer, self.session.feature_spec.slices()["progress"])


@ray.remote
class RolloutActor:
    """Restartable, so its constructor takes plain values only: the worker's index and the run's
    actor names. It looks up the task server and the learner by name, and the spec (the track's
    arrays make it large) comes from the task server. An object-store argument or an actor handle
    could be gone when Ray re-runs the constructor (ray-project/ray#53727)."""

    def __init__(self, worker_id: int, names: dict[str, str]):
        import torch

        torch.set_num_threads(1)
        task_server, learner = ray.get_actor(names["tasks"]), ray.get_actor(names["learner"])
        spec = ray.get(task_server.spec.remote())
        if spec.cluster.rollout_niceness:
            os.nice(spec.cluster.rollout_niceness)  # cluster.rollout_niceness: the learner first
        from sophy.env.features import FeatureSpec
        from sophy.scenarios.opponents import Population

        obs_dim = FeatureSpec.default(spec.env.features, spec.car).size
        self.worker = build_worker(spec, Population(spec.opponents, obs_dim, spec.algo), worker_id)
        self.worker_id = worker_id
        self.task_server, self.learner = task_server, learner
        self._pending = None
        # A restart the driver never sees fail (the actor was idle, held back by the replay
        # ratio) must not leave the new process acting with untrained networks.
        self.worker.set_weights(*ray.get(learner.acting_weights.remote()))

    def set_weights(self, weights: dict, version: int) -> None:
        self.worker.set_weights(weights, version)

    def add_snapshot(self, epoch: int, weights: dict) -> None:
        self.worker.population.add_snapshot(epoch, weights)

    def run_chunk(self, n_steps: int) -> int:
        chunk = self.worker.collect(n_steps, lambda wid: ray.get(self.task_server.next_task.remote(wid)))
        if self._pending is not None:
            ray.get(self._pending)  # back-pressure: one chunk in flight per worker
        self._pending = self.learner.add_chunk.remote(chunk.transitions, chunk.car_steps, chunk.reports, chunk.timers)
        return chunk.car_steps

    def pid(self) -> int:
        return os.getpid()

    def niceness(self) -> int:
        return os.nice(0)


class RayRun:
    """The driver loop; ``session`` is used for its spec and its progress callback only."""

    def __init__(self, session: RunSession, sink_factory: Callable[[], Any] | None = None):
        self.session = session
        spec = session.spec
        c = spec.cluster
        run_token = uuid.uuid4().hex[:12]  # names unique to this run, in a cluster shared by others
        names = {"tasks": f"sophy-{run_token}-tasks", "learner": f"sophy-{run_token}-learner"}
        # colocated, the learner's session hands out the tasks itself: no task server (an idle
        # actor still costs a few % of a core on 2)
        self.task_server = None if c.colocate else TaskServerActor.options(num_cpus=0, name=names["tasks"]).remote(
            spec, session.factory.eval_time_limit_s)
        cpus = c.cpus_learner + (c.rollout_workers * c.cpus_per_worker if c.colocate else 0.0)
        self.learner = LearnerActor.options(num_cpus=cpus, name=names["learner"]).remote(
            spec, sink_factory, self.task_server)
        self.workers = [] if c.colocate else [
            RolloutActor.options(num_cpus=c.cpus_per_worker, max_restarts=c.max_restarts, max_task_retries=0).remote(
                i, names)
            for i in range(c.rollout_workers)
        ]
        self.weights_ref = self.learner.weights.remote()
        self.version = 0
        self.restarts = 0

    def _start(self, w) -> ray.ObjectRef:
        w.set_weights.remote(self.weights_ref, self.version)
        return w.run_chunk.remote(self.session.spec.trainer.chunk_steps)

    def run(self) -> RunResult:
        if self.session.spec.cluster.colocate:
            return self._finish(self._run_colocated(), {})
        pending = {self._start(w): w for w in self.workers}
        held: list = []  # workers paused so the data stays at car_steps_per_update per update
        train_ref = self.learner.train.remote(TRAIN_BATCH)
        stopped_by = None
        owed = 0.0
        try:
            while stopped_by is None:
                if held and owed <= MAX_OWED:
                    for w in held:
                        pending[w.run_chunk.remote(self.session.spec.trainer.chunk_steps)] = w
                    held = []
                ready, _ = ray.wait([train_ref, *pending], num_returns=1, timeout=2.0)
                for ref in ready:
                    if ref == train_ref:
                        out = ray.get(ref)
                        owed = out["state"]["owed"]
                        self.task_server.set_ready.remote(out["state"]["ready"])
                        self.session.progress(out["state"])
                        if out["epoch_ended"]:
                            self.weights_ref = self.learner.weights.remote()
                            self.version = out["state"]["updates"]
                            self.task_server.on_epoch.remote(out["state"]["epoch"])
                            for w in self.workers:
                                w.set_weights.remote(self.weights_ref, self.version)
                                if out["snapshot"]:
                                    w.add_snapshot.remote(out["state"]["epoch"], self.weights_ref)
                        stopped_by = out["stop"]
                        train_ref = self.learner.train.remote(TRAIN_BATCH)
                    else:
                        w = pending.pop(ref)
                        try:
                            ray.get(ref)
                        except RayActorError:
                            self.restarts += 1  # Ray restarts the actor; give it the weights again
                            pending[self._start(w)] = w
                            continue
                        if owed > MAX_OWED:
                            held.append(w)
                        else:
                            pending[w.run_chunk.remote(self.session.spec.trainer.chunk_steps)] = w
        except KeyboardInterrupt:
            stopped_by = "interrupted"
        return self._finish(stopped_by, pending)

    def _run_colocated(self) -> str:
        stopped_by = None
        try:
            while stopped_by is None:
                out = ray.get(self.learner.take_turns.remote(1.0))
                self.session.progress(out["state"])
                stopped_by = out["stop"]
        except KeyboardInterrupt:
            stopped_by = "interrupted"
        return stopped_by

    def _finish(self, stopped_by: str, pending: dict) -> RunResult:
        ray.wait(list(pending), num_returns=len(pending), timeout=30.0)
        result = ray.get(self.learner.finish.remote(stopped_by))
        self.replay_hist = ray.get(self.learner.replay_positions.remote())
        for w in self.workers:
            ray.kill(w)
        if self.task_server is not None:
            ray.kill(self.task_server)
        ray.kill(self.learner)
        return result


def _check_live(address: str) -> None:
    """SophyInputError unless a Ray cluster answers at ``address`` (``auto``: the one Ray would
    pick); ray.init itself would retry a dead address for minutes."""
    import socket

    from ray._private.services import get_ray_address_from_environment

    hint = "start one with `ray start --head`, or train on the local default"
    try:
        resolved = get_ray_address_from_environment(address, None)
    except ConnectionError:
        raise SophyInputError(f"cluster.address={address}: no live Ray cluster found; {hint}") from None
    if resolved and "://" not in resolved and ":" in resolved:
        host, port = resolved.rsplit(":", 1)
        try:
            socket.create_connection((host, int(port)), timeout=3.0).close()
        except (OSError, ValueError):
            raise SophyInputError(f"cluster.address={address}: no live Ray cluster at {resolved}; {hint}") from None


def start_ray(cluster, log_to_driver: bool = False) -> None:
    """Join ``cluster.address`` (or ``$RAY_ADDRESS``), or start a local cluster with explicit CPUs.
    Once per process: a multirun reuses it. ``log_to_driver``: the workers' output printed here."""
    import os

    if ray.is_initialized():
        return
    address = cluster.address or os.environ.get("RAY_ADDRESS")
    if address:
        _check_live(address)
        ray.init(address=address, log_to_driver=log_to_driver)
    else:
        # "local": always a cluster of our own, whatever a stale ray_current_cluster file says.
        # Worker niceness 0, not Ray's 15: the actors are the job, not background work. At nice 15
        # any other process on the machine starves them (a 2-epoch smoke run took 31 s alone and
        # 137 s beside one busy core, with the same CPU time).
        ray.init(address="local", num_cpus=cluster.num_cpus, include_dashboard=False, log_to_driver=log_to_driver,
                 _system_config={"worker_niceness": 0})


def run_ray(session: RunSession, sink_factory: Callable[[], Any] | None = None) -> RunResult:
    """Run the session on Ray; the learner actor logs through ``sink_factory()`` (a picklable
    callable that makes a metrics sink in the actor's process), or nowhere."""
    return RayRun(session, sink_factory).run()
