"""MLflow wiring: the embedded SQLite store under runs/, experiments, and a batched metric sink.

The default tracking URI is ``sqlite:///<runs>/mlflow.db`` with artifacts under
``<runs>/mlartifacts/<experiment>``; ``mlflow.tracking_uri`` points at a shared server instead.
Metrics are buffered and sent with ``log_batch`` (about 50x faster than one call per metric).
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterator
from pathlib import Path

from sophy.core.errors import SophyInputError
from sophy.core.paths import runs_dir


def tracking_uri(configured: str | None = None) -> str:
    if configured:
        return configured
    root = runs_dir()
    root.mkdir(parents=True, exist_ok=True)
    return f"sqlite:///{root / 'mlflow.db'}"


def client(uri: str):
    import mlflow
    from mlflow.tracking import MlflowClient

    mlflow.set_tracking_uri(uri)
    return MlflowClient(tracking_uri=uri)


def ensure_experiment(mlflow_client, name: str) -> str:
    """The experiment id, created (with its artifacts under runs/) if missing."""
    exp = mlflow_client.get_experiment_by_name(name)
    if exp is not None:
        return exp.experiment_id
    location = (runs_dir() / "mlartifacts" / name).resolve().as_uri()
    return mlflow_client.create_experiment(name, artifact_location=location)


#: Set by a sweep launcher that runs its jobs in other processes: JSON of
#: ``{tracking uri: {experiment id: parent run id}}``, the parent runs it made once, before the jobs.
SWEEP_PARENTS_ENV = "SOPHY_SWEEP_PARENTS"


def create_sweep_parent(mlflow_client, experiment_id: str, sweep_dir: str) -> str:
    """A running parent run for the jobs of the sweep in ``sweep_dir``; its id."""
    run = mlflow_client.create_run(experiment_id, run_name=f"sweep-{Path(sweep_dir).name}", tags={"sophy.sweep": sweep_dir})
    return run.info.run_id


def sweep_parents(stores: list[tuple[str | None, str]], sweep_dir: str) -> dict[str, dict[str, str]]:
    """For the jobs' ``(tracking uri or None, experiment name)``: create each store and
    experiment once, and one running parent run per experiment. ``{uri: {experiment id: run id}}``."""
    out: dict[str, dict[str, str]] = {}
    for configured, name in stores:
        uri = tracking_uri(configured)
        cl = client(uri)
        exp = ensure_experiment(cl, name)
        runs = out.setdefault(uri, {})
        if exp not in runs:
            runs[exp] = create_sweep_parent(cl, exp, sweep_dir)
    return out


def finish_sweep_parents(parents: dict[str, dict[str, str]], ok: bool) -> None:
    for uri, runs in parents.items():
        cl = client(uri)
        for run_id in runs.values():
            cl.set_terminated(run_id, "FINISHED" if ok else "FAILED")


def sweep_parent_from_env(uri: str, experiment_id: str) -> str | None:
    """The parent run a launcher made for this store and experiment (``$SOPHY_SWEEP_PARENTS``)."""
    import json
    import os

    raw = os.environ.get(SWEEP_PARENTS_ENV)
    return json.loads(raw).get(uri, {}).get(experiment_id) if raw else None


def _no_lap_yet(key: str, value: float) -> bool:
    """NaN lap times mean "no lap yet", not a broken number."""
    return value != value and key.endswith(("lap_s", "lap_time_s"))


class MlflowSink:
    """``sink(metrics, step)``: finite values buffered, flushed as one ``log_batch``."""

    def __init__(self, mlflow_client, run_id: str, flush_every: int = 10):
        self.client, self.run_id = mlflow_client, run_id
        self.flush_every = flush_every
        self._buffer: list = []
        self._calls = 0
        #: Non-finite values are not stored (MLflow cannot plot them); they are counted per key,
        #: and the running total goes out as the metric ``sink.nonfinite_dropped``.
        self.dropped: dict[str, int] = {}

    def __call__(self, metrics: dict[str, float], step: int) -> None:
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        dropped = 0
        for key, value in metrics.items():
            value = float(value)
            if math.isfinite(value):
                self._buffer.append(Metric(key.replace("/", "."), value, now, int(step)))
            elif not _no_lap_yet(key, value):
                self.dropped[key] = self.dropped.get(key, 0) + 1
                dropped += 1
        if dropped:
            self._buffer.append(Metric("sink.nonfinite_dropped", float(sum(self.dropped.values())), now, int(step)))
        self._calls += 1
        if self._calls % self.flush_every == 0:
            self.flush()

    def flush(self) -> None:
        while self._buffer:
            part, self._buffer = self._buffer[:1000], self._buffer[1000:]
            self.client.log_batch(self.run_id, metrics=part)

    def log_artifact(self, path: str | Path, artifact_path: str | None = None) -> None:
        self.client.log_artifact(self.run_id, str(path), artifact_path)

    def log_params(self, params: dict[str, str]) -> None:
        from mlflow.entities import Param

        items = [Param(k, v) for k, v in params.items()]
        for i in range(0, len(items), 100):
            self.client.log_batch(self.run_id, params=items[i : i + 100])


class TrackedRun:
    """The run of a :func:`tracked_run` block: its id and sink, and the status it ends with
    (FINISHED unless the block sets another). ``status_before``: a reopened run's status."""

    def __init__(self, mlflow_client, run_id: str, status_before: str | None):
        self.client, self.run_id, self.status_before = mlflow_client, run_id, status_before
        self.sink = MlflowSink(mlflow_client, run_id)
        self.status = "FINISHED"
        self.started = False  # set once the work has begun: a reopened run that fails before keeps its status


@contextlib.contextmanager
def tracked_run(mlflow_client, experiment_id: str, run_name: str, tags: dict[str, str] | None = None,
                parent_run_id: str | None = None, reopen: str | None = None) -> Iterator[TrackedRun]:
    """The one owner of an MLflow run's lifecycle, for a ``with`` block: a new run (nested under
    ``parent_run_id`` if given) or the run ``reopen`` set RUNNING again. It ends with the block's
    ``status`` (FINISHED by default), KILLED on Ctrl-C, FAILED on any other error (which
    propagates); a reopened run whose work never started goes back to its status before. The
    sink is flushed first."""
    status_before = None
    if reopen:
        status_before = mlflow_client.get_run(reopen).info.status
        mlflow_client.update_run(reopen, status="RUNNING")
        run_id = reopen
    else:
        tags = dict(tags or {})
        if parent_run_id:
            tags["mlflow.parentRunId"] = parent_run_id
        run_id = mlflow_client.create_run(experiment_id, run_name=run_name, tags=tags).info.run_id
    run = TrackedRun(mlflow_client, run_id, status_before)
    try:
        yield run
    except KeyboardInterrupt:
        run.status = "KILLED"
        raise
    except BaseException:
        run.status = status_before if (status_before is not None and not run.started) else "FAILED"
        raise
    finally:
        run.sink.flush()
        mlflow_client.set_terminated(run_id, run.status)


class MlflowSinkFactory:
    """A picklable recipe for an :class:`MlflowSink` on one run, for processes that log on their
    own (a Ray learner actor): the CLI hands it down, so no lower layer imports MLflow."""

    def __init__(self, tracking_uri: str, run_id: str):
        self.tracking_uri, self.run_id = tracking_uri, run_id

    def __call__(self) -> "MlflowSink":
        return MlflowSink(client(self.tracking_uri), self.run_id)


def local_path(uri: str, tracking: str | None = None) -> str:
    """A local path for a checkpoint path or an MLflow URI (``models:/name@alias``, ``runs:/...``).

    A missing store, registered model, alias, version or run is a one-line CheckpointError, and
    asking never creates a store that was not there.
    """
    if not ("://" in uri or uri.startswith(("models:/", "runs:/"))):
        return uri
    import mlflow

    from sophy.core.errors import CheckpointError

    store = tracking or tracking_uri_if_present()
    if store is None:
        raise CheckpointError(f"{uri}: no MLflow store at {runs_dir() / 'mlflow.db'}")
    mlflow.set_tracking_uri(store)
    if uri.startswith("models:/"):
        _check_model(client(store), uri)
    from mlflow.exceptions import MlflowException

    try:
        return mlflow.artifacts.download_artifacts(artifact_uri=uri)
    except (MlflowException, OSError) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
        raise CheckpointError(f"{uri}: cannot download ({first})") from None


def tracking_uri_if_present() -> str | None:
    """The embedded store's URI if its database exists (None: nothing to read, and none made)."""
    path = runs_dir() / "mlflow.db"
    return f"sqlite:///{path}" if path.is_file() else None


def _check_model(cl, uri: str) -> None:
    from mlflow.exceptions import MlflowException

    from sophy.core.errors import CheckpointError

    ref = uri[len("models:/"):]
    name, alias, version = ref, None, None
    if "@" in ref:
        name, alias = ref.split("@", 1)
    elif "/" in ref:
        name, version = ref.split("/", 1)
    try:
        cl.get_registered_model(name)
    except MlflowException:
        raise CheckpointError(f"{uri}: no registered model {name!r} in the MLflow store") from None
    try:
        if alias:
            cl.get_model_version_by_alias(name, alias)
        elif version:
            cl.get_model_version(name, version)
    except MlflowException:
        what = f"alias {alias!r}" if alias else f"version {version}"
        raise CheckpointError(f"{uri}: registered model {name!r} has no {what}") from None


class MlflowRunQuery:
    """:class:`sophy.selection.candidates.RunQuery` on an MLflow store: the runs sophy train
    recorded (tagged with their folder, ``sophy.run_dir``)."""

    def __init__(self, tracking_uri: str):
        if tracking_uri.startswith("sqlite:///") and not Path(tracking_uri[len("sqlite:///"):]).is_file():
            raise SophyInputError(f"no MLflow store at {tracking_uri[len('sqlite:///'):]}; train first (or name select.sources)")
        self.uri = tracking_uri
        self.client = client(tracking_uri)

    def experiment_runs(self, experiment: str) -> list[tuple[str, Path, str]]:
        exp = self.client.get_experiment_by_name(experiment)
        if exp is None:
            raise SophyInputError(f"select: no MLflow experiment {experiment!r} in {self.uri}; train first or name sources")
        found = self.client.search_runs([exp.experiment_id], filter_string="tags.`sophy.run_dir` != ''")
        return [(r.info.run_name or r.info.run_id[:8], Path(r.data.tags["sophy.run_dir"]), r.info.run_id) for r in found]

    def run(self, run_id: str) -> tuple[str, Path, str]:
        from mlflow.exceptions import MlflowException

        try:
            r = self.client.get_run(run_id)
        except MlflowException:
            raise SophyInputError(f"no MLflow run {run_id} in {self.uri}") from None
        return r.info.run_name or run_id[:8], Path(r.data.tags.get("sophy.run_dir", "")), r.info.run_id


def register_models(mlflow_client, run_id: str, model: str, candidates: list[tuple[str, Path]], winner: str,
                    sink: "MlflowSink") -> dict[str, str]:
    """A model version per candidate (its checkpoint logged under ``candidates/``), the alias
    ``champion`` on the winner's; returns the version of each candidate."""
    import re

    from mlflow.exceptions import MlflowException

    try:
        mlflow_client.get_registered_model(model)
    except MlflowException:
        mlflow_client.create_registered_model(model, description="sophy policies chosen by sophy select")
    run = mlflow_client.get_run(run_id)
    versions = {}
    for name, path in candidates:
        sub = f"candidates/{re.sub(r'[^A-Za-z0-9_.-]', '_', name)}"
        sink.log_artifact(path, sub)
        mv = mlflow_client.create_model_version(model, source=f"{run.info.artifact_uri}/{sub}", run_id=run_id,
                                                tags={"candidate": name, "checkpoint": str(path)})
        versions[name] = mv.version
    mlflow_client.set_registered_model_alias(model, "champion", versions[winner])
    return versions
