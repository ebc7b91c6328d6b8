"""``sophy train [overrides]``: mixed-scenario QR-SAC training, on Ray or in-process, in MLflow.

Hydra owns the argument parser, so ``-m`` sweeps, ``--cfg job`` and ``--help`` work as usual.
Before Hydra runs, every override (each value of each sweep) is composed and validated, so a
typo or a bad value exits with code 2 and one line, and no run folder or MLflow run is made.
"""

from __future__ import annotations

import atexit
import contextlib
import itertools
import json
import sys
import time
from pathlib import Path
from typing import Any

from sophy.core.errors import SophyInputError
from sophy.orchestration.resume import override_key, resumed_config
from sophy.orchestration.resume import resolve_resume as _resolve_resume

_PARENT_RUNS: dict[str, str] = {}  # experiment id -> parent run of this multirun


# ---------------------------------------------------------------------- validation
def _sweep_combinations(overrides: list[str], multirun: bool, limit: int = 32) -> list[list[str]]:
    if not multirun:
        return [overrides]
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parsed = OverridesParser.create().parse_overrides(overrides)
    choices = []
    for o in parsed:
        key = o.get_key_element()
        if o.is_sweep_override():
            choices.append([f"{key}={v}" for v in o.sweep_string_iterator()])
        else:
            choices.append([o.input_line])
    return [list(c) for c in itertools.islice(itertools.product(*choices), limit)]


def validate_overrides(overrides: list[str], multirun: bool) -> None:
    """Compose and build every run the overrides describe; raise SophyInputError on any problem."""
    from hydra.errors import HydraException

    from sophy.cli.hydra_entry import compose_checked
    from sophy.cli.schema import build_run_spec

    try:
        combos = _sweep_combinations(overrides, multirun)
    except HydraException as exc:
        raise SophyInputError(_first_line(exc)) from None
    resume = _resume_arg(overrides)
    if resume is not None:
        if multirun:
            raise SophyInputError("resume: resumes one run; drop -m")
        _, run_dir, _ = resolve_resume(resume)
        spec, _ = build_run_spec(resumed_config(run_dir, overrides), Path("/dev/null"), None)
        _join_cluster(spec.cluster)
        return
    for container in compose_checked("train", combos):
        spec, _ = build_run_spec(container, Path("/dev/null"), None)
        _join_cluster(spec.cluster)


def _join_cluster(cluster) -> None:
    """A named Ray cluster must be live before anything starts (the process stays joined)."""
    import os

    if cluster.runner == "ray" and (cluster.address or os.environ.get("RAY_ADDRESS")):
        from sophy.orchestration.ray_runner import start_ray

        start_ray(cluster)


def _first_line(exc: Exception) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


# ---------------------------------------------------------------------- resume
def _resume_arg(overrides: list[str]) -> str | None:
    values = [o.split("=", 1)[1] for o in overrides if override_key(o) == "resume" and "=" in o]
    return values[-1] if values and values[-1] not in ("", "null") else None


def _find_run(run_id: str) -> Path:
    """A recorded run's folder, from the MLflow store."""
    from sophy.reports.run_store import MlflowRunQuery, tracking_uri

    return MlflowRunQuery(tracking_uri()).run(run_id)[1]


def resolve_resume(resume: Any, warn=None):
    """:func:`sophy.orchestration.resume.resolve_resume` with MLflow as the run store."""
    return _resolve_resume(resume, warn, _find_run)


def run_job(cfg) -> float:
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf

    from sophy.cli.schema import build_run_spec

    hc = HydraConfig.get()
    container = OmegaConf.to_container(cfg, resolve=True)
    try:
        warn = lambda msg: print(msg, file=sys.stderr)  # noqa: E731
        ckpt, resume_dir, resume_run = resolve_resume(container.get("resume"), warn)
        if resume_dir is not None:  # the run folder is the source of truth
            container = resumed_config(resume_dir, list(hc.overrides.task))
        run_dir = resume_dir or Path(hc.runtime.output_dir).resolve()
        spec, ml = build_run_spec(container, run_dir, ckpt)
    except SophyInputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    from sophy.reports import run_store

    uri = run_store.tracking_uri(ml.tracking_uri)
    cl = run_store.client(uri)
    experiment_id = run_store.ensure_experiment(cl, ml.experiment or spec.track.name)
    tags = {"sophy.run_dir": str(run_dir), "sophy.track": spec.track.name, "sophy.car": spec.car.name}
    name = container.get("run_name") or f"{spec.track.name}-{spec.mix.name}-{run_dir.name}"
    parent = run_store.sweep_parent_from_env(uri, experiment_id) or _sweep_parent(cl, experiment_id, hc)
    with run_store.tracked_run(cl, experiment_id, name, tags, parent,
                               reopen=resume_run) as tracked:
        run_id, sink = tracked.run_id, tracked.sink
        _record_run(run_dir, hc, cfg, container, sink, run_id, experiment_id, uri, ckpt, resume_dir, tracked.status_before,
                    resolved={"learner.threads": str(spec.algo.threads), "cluster.colocated": str(spec.cluster.colocate)})
        _teacher(spec, sink)
        _interrupt_on_signals()
        result, session = _train(spec, sink, uri)
        tracked.started = True
        tracked.status = "KILLED" if result.stopped_by == "interrupted" else "FAILED" if result.failure else "FINISHED"
        if result.failure:
            cl.set_tag(run_id, "sophy.failure", result.failure[:5000])
        _artifacts(session, sink, result, run_dir)
    sink.flush()
    if result.failure:
        # on its own line: the progress display leaves its last line open
        print(f"\nerror: {result.failure}; last good checkpoint: {result.checkpoint or 'none'}", file=sys.stderr)
        raise SystemExit(1)
    _summary(spec, result, run_id, uri)
    ratio = result.best_lap_s / result.reference_lap_s
    return ratio if ratio == ratio and ratio != float("inf") else 1e9


def _sweep_parent(cl, experiment_id: str, hc) -> str | None:
    """In a multirun, the sweep's parent MLflow run (one per experiment, finished at exit)."""
    from hydra.types import RunMode

    if hc.mode != RunMode.MULTIRUN:
        return None
    if experiment_id not in _PARENT_RUNS:
        from sophy.reports import run_store

        _PARENT_RUNS[experiment_id] = run_store.create_sweep_parent(cl, experiment_id, hc.sweep.dir)
        atexit.register(cl.set_terminated, _PARENT_RUNS[experiment_id], "FINISHED")
    return _PARENT_RUNS[experiment_id]


def _record_run(run_dir: Path, hc, cfg, container: dict, sink, run_id: str, experiment_id: str, uri: str, ckpt,
                resume_dir: Path | None, status_before: str | None, resolved: dict[str, str]) -> None:
    """The run folder's records: ``run.json`` and ``config.yaml`` (and the params, with the
    values the spec resolved: ``resolved``) once, a line of ``resumes.jsonl`` per resume."""
    from omegaconf import OmegaConf

    from sophy.cli.schema import flat_params

    run_dir.mkdir(parents=True, exist_ok=True)
    if resume_dir is None:  # written once; a resume appends a record instead
        (run_dir / "run.json").write_text(json.dumps({"mlflow_run_id": run_id, "experiment_id": experiment_id, "tracking_uri": uri}))
        (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg))
        from sophy.agent.precision import precision_label, resolve_precision

        precision = resolve_precision(str(container.get("algo", {}).get("precision", "auto")), warn=lambda m: None)
        sink.log_params({**flat_params(container), "learner.precision": precision_label(precision),
                         **resolved})
    else:
        with open(run_dir / "resumes.jsonl", "a") as f:
            f.write(json.dumps({"time": time.strftime("%Y-%m-%dT%H:%M:%S"), "checkpoint": str(ckpt),
                                "overrides": [o for o in hc.overrides.task if override_key(o) != "resume"],
                                "mlflow_status_before": status_before}) + "\n")


def _teacher(spec, sink) -> None:
    """With a teacher (algo.teacher_weight > 0): its pace, found once for the track and car and
    written into the spec before any worker starts; printed and logged as params."""
    from sophy.orchestration.run_session import resolve_teacher

    pace = resolve_teacher(spec)
    if pace is None:
        return
    from sophy.scenarios.teacher import fastest_clean_pace

    found = fastest_clean_pace(spec.track, spec.car)  # cached on disk by resolve_teacher
    lap = f", its clean lap {found.ratio:.3f}x the reference" if pace == found.pace and found.lap_s == found.lap_s else ""
    print(f"teacher: the built-in AI at pace {pace:.2f}{lap}", file=sys.stderr)
    sink.log_params({"teacher.pace": f"{pace:g}", "teacher.clean_lap_ratio": f"{found.ratio:.4f}"})


def _interrupt_on_signals() -> None:
    """Ctrl-C (also when started in the background, where SIGINT starts ignored) and SIGTERM
    stop the run cleanly: the runners catch KeyboardInterrupt and write a final checkpoint."""
    import signal

    def stop(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)


def _lap(state: dict) -> str:
    best = state["best_lap_s"]
    return f"{best:.2f} s ({best / state['reference_lap_s']:.3f}x ref)" if best < float("inf") else "-"


class EpochLines:
    """Progress for output that is not a terminal: one line on stderr each time an epoch ends,
    with the updates, the updates per second since the previous line, and the best clean lap."""

    def __init__(self, stream=None):
        self.stream = stream
        self.epoch: int | None = None
        self.updates = 0
        self.t = time.perf_counter()

    def __call__(self, state: dict) -> None:
        now = time.perf_counter()
        if self.epoch is None:  # the first report: the run's start (or the resumed epoch)
            self.epoch, self.updates, self.t = state["epoch"], state["updates"], now
            return
        if state["epoch"] == self.epoch:
            return
        rate = (state["updates"] - self.updates) / max(now - self.t, 1e-9)
        print(f"sophy train: epoch {state['epoch']} | updates {state['updates']:,} | {rate:.1f} updates/s | "
              f"best clean lap {_lap(state)} | {state['minutes']:.1f} min", file=self.stream or sys.stderr, flush=True)
        self.epoch, self.updates, self.t = state["epoch"], state["updates"], now


def _train(spec, sink, uri: str):
    from rich.console import Console
    from rich.live import Live

    from sophy.orchestration.run_session import RunSession

    console = Console(stderr=True)
    if console.is_terminal:
        live = Live(console=console, refresh_per_second=2, transient=False)

        def progress(state: dict) -> None:
            phase = "training" if state["ready"] else f"warm-up (replay {state['replay']:,})"
            live.update(f"[bold]sophy train[/] {phase} | epoch {state['epoch']} | updates {state['updates']:,} | "
                        f"car-steps {state['car_steps']:,} | best lap {_lap(state)} | {state['minutes']:.1f} min")
    else:  # a log file or CI: a live bar would show only at the end, so one plain line an epoch
        live = contextlib.nullcontext()
        progress = EpochLines()

    ray_mode = spec.cluster.runner == "ray"
    session = RunSession(spec, sink, progress, build_trainer=not ray_mode)
    with live:
        if ray_mode:
            from sophy.orchestration.ray_runner import RayRun, start_ray

            start_ray(spec.cluster)
            sink.flush()
            from sophy.reports.run_store import MlflowSinkFactory

            run = RayRun(session, MlflowSinkFactory(uri, sink.run_id) if sink.run_id else None)
            result = run.run()
            session.replay_hist = run.replay_hist
        else:
            from sophy.orchestration.inprocess import run_inprocess

            result = run_inprocess(session)
    return result, session


def _artifacts(session, sink, result, run_dir: Path) -> None:
    from sophy.learner.trainer import replay_positions
    from sophy.reports.training_plots import learning_curve, replay_by_position

    plots = run_dir / "plots"
    plots.mkdir(exist_ok=True)
    sink.log_artifact(run_dir / "config.yaml")
    learning_curve(result.evals, result.reference_lap_s, plots / "learning_curve.png")
    if session.trainer is not None:
        hist = replay_positions(session.trainer, session.feature_spec.slices()["progress"])
    else:
        hist = session.replay_hist
    replay_by_position(hist, plots / "replay_by_position.png")
    for p in plots.iterdir():
        sink.log_artifact(p, "plots")
    summary = {
        "epochs": result.epochs, "updates": result.updates, "car_steps": result.car_steps,
        "minutes": result.wall_s / 60, "best_lap_s": result.best_lap_s, "reference_lap_s": result.reference_lap_s,
        "first_clean_lap_min": result.first_clean_lap_min, "stopped_by": result.stopped_by, "evals": result.evals,
        "best_policy_lap_s": result.best_policy_lap_s,
    }
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    sink.log_artifact(run_dir / "summary.json")
    if result.checkpoint is not None:
        sink.log_artifact(run_dir / "checkpoints" / "latest" / "checkpoint.pt", "checkpoints/latest")
    best = run_dir / "checkpoints" / "best"
    if (best / "checkpoint.pt").is_file():
        sink.log_artifact(best / "checkpoint.pt", "checkpoints/best")
        sink.log_artifact(best / "eval.json", "checkpoints/best")


def _summary(spec, result, run_id: str, uri: str) -> None:
    best = result.best_lap_s
    ratio = f"{best / result.reference_lap_s:.3f}x" if best < float("inf") else "-"
    lap = f"{best:.2f} s" if best < float("inf") else "none yet"
    first = f"{result.first_clean_lap_min:.1f} min" if result.first_clean_lap_min is not None else "-"
    print(f"sophy train: {spec.track.name} / {spec.car.name} / {spec.mix.name}, stopped by {result.stopped_by}")
    print(f"  epochs {result.epochs}, updates {result.updates:,}, car-steps {result.car_steps:,}, {result.wall_s / 60:.1f} min")
    print(f"  best clean lap {lap} (reference {result.reference_lap_s:.2f} s, {ratio}); first clean lap at {first}")
    print(f"  checkpoint: {result.checkpoint}")
    if result.best_policy_lap_s < float("inf"):
        best = result.best_policy_lap_s
        print(f"  best clean policy: {spec.run_dir / 'checkpoints' / 'best'} ({best:.2f} s, "
              f"{best / result.reference_lap_s:.3f}x, every eval car clean)")
    print(f"  MLflow run: {run_id} ({uri})")


# ---------------------------------------------------------------------- entry
def run(argv: list[str]) -> int:
    from sophy.cli.hydra_entry import expand_track_path, overrides_of, passthrough, run_hydra

    argv = expand_track_path(argv)
    if not passthrough(argv):
        overrides = overrides_of(argv)
        validate_overrides(overrides, any(a in ("-m", "--multirun") for a in argv))
        resume = _resume_arg(overrides)
        if resume is not None:  # Hydra writes nothing new: the job runs in the run's own folder
            run_dir = resolve_resume(resume)[1]
            argv = [*argv, f"hydra.run.dir={run_dir}", "hydra.output_subdir=null"]
    return run_hydra("train", "sophy train", argv, run_job)
