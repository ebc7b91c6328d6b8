"""Finding and loading the candidate checkpoints for selection."""

from __future__ import annotations

import json
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from sophy.agent.policy import Policy
from sophy.scenarios.hybrid import HybridDriver, load_driver
from sophy.core.errors import CheckpointError, SophyInputError


@dataclass
class Candidate:
    name: str  # short and unique: <run name or folder>/epoch_NNNN
    path: Path
    policy: Policy | HybridDriver
    run_id: str | None = None


def _epoch_checkpoints(run_dir: Path, max_per_run: int) -> list[Path]:
    """The run's last ``max_per_run`` epoch checkpoints (all with 0), and its best clean policy
    (``checkpoints/best/``, kept by its evals) ahead of them unless it is one of them."""
    ckpts = run_dir / "checkpoints"
    paths = sorted(ckpts.glob("epoch_*/checkpoint.pt"))
    paths = paths[-max_per_run:] if max_per_run > 0 else paths
    best = ckpts / "best" / "checkpoint.pt"
    if best.is_file():
        try:
            source = json.loads((best.parent / "eval.json").read_text())["source"]
        except (OSError, ValueError, KeyError, TypeError):
            source = None
        if source not in {p.parent.name for p in paths}:
            paths = [best, *paths]
    return paths


class RunQuery(Protocol):
    """Where training runs are recorded (the CLI passes ``reports.run_store.MlflowRunQuery``).
    Each run is ``(label, run folder, run id)``; unknown ones raise :class:`SophyInputError`."""

    def experiment_runs(self, experiment: str) -> list[tuple[str, Path, str]]: ...

    def run(self, run_id: str) -> tuple[str, Path, str]: ...


def _is_run_id(s: object) -> bool:
    return re.fullmatch(r"[0-9a-f]{32}", str(s)) is not None


def needs_run_store(sources: list[str] | None) -> bool:
    """Whether the sources name runs by MLflow id (or name none: every run of the experiment)."""
    return sources is None or any(_is_run_id(s) for s in sources)


def discover(sources: list[str] | None, experiment: str, max_per_run: int,
             query: RunQuery | None) -> list[tuple[str, Path, str | None]]:
    """(name, checkpoint path, run id) for every candidate the sources name: every run of the
    experiment when ``sources`` is None, else run ids, run folders and checkpoint files."""
    found: list[tuple[str, Path, str | None]] = []
    runs: list[tuple[str, Path, str]] = []
    if needs_run_store(sources):
        if query is None:
            raise SophyInputError("select: finding runs needs a run store; name select.sources as folders or files")
        if sources is None:
            runs = query.experiment_runs(experiment)
        else:
            runs = [query.run(str(s)) for s in sources if _is_run_id(s)]
    for label, run_dir, run_id in runs:
        for p in _epoch_checkpoints(run_dir, max_per_run):
            found.append((f"{label}/{p.parent.name}", p, run_id))
    for s in sources or []:
        if _is_run_id(s):
            continue
        p = Path(s).expanduser()
        if p.is_dir() and (p / "checkpoints").is_dir():
            found.extend((f"{p.name}/{c.parent.name}", c, None) for c in _epoch_checkpoints(p, max_per_run))
        else:
            found.append((p.parent.name if p.name == "checkpoint.pt" else p.name, p, None))
    return found


def load_candidates(found: list[tuple[str, Path, str | None]], warn=None) -> list[Candidate]:
    """Load each checkpoint; a missing or corrupt one is reported in one line and skipped."""
    warn = warn or (lambda msg: print(msg, file=sys.stderr))
    out, names = [], set()
    for name, path, run_id in found:
        try:
            policy = load_driver(path)  # the hybrid of a proposal run, as it races
        except CheckpointError as exc:
            warn(f"skipped: {exc}")
            continue
        base, k = name, 2
        while name in names:
            name, k = f"{base}#{k}", k + 1
        names.add(name)
        out.append(Candidate(name, Path(path), policy, run_id))
    return out
