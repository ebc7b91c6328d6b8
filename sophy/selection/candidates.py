"""Finding and loading the candidate checkpoints for selection."""

from __future__ import annotations

import re
import sys
from dataclasses import dataclass
from pathlib import Path

from sophy.agent.policy import Policy
from sophy.core.errors import CheckpointError, SophyInputError


@dataclass
class Candidate:
    name: str  # short and unique: <run name or folder>/epoch_NNNN
    path: Path
    policy: Policy
    run_id: str | None = None


def _epoch_checkpoints(run_dir: Path, max_per_run: int) -> list[Path]:
    paths = sorted((run_dir / "checkpoints").glob("epoch_*/checkpoint.pt"))
    return paths[-max_per_run:] if max_per_run > 0 else paths


def discover(sources: list[str] | None, experiment: str, max_per_run: int, tracking_uri: str) -> list[tuple[str, Path, str | None]]:
    """(name, checkpoint path, run id) for every candidate the sources name."""
    found: list[tuple[str, Path, str | None]] = []
    runs: list[tuple[str, Path, str]] = []
    if sources is None or any(re.fullmatch(r"[0-9a-f]{32}", str(s)) for s in sources):
        from sophy.reports.mlflow_store import client

        if tracking_uri.startswith("sqlite:///") and not Path(tracking_uri[len("sqlite:///"):]).is_file():
            raise SophyInputError(f"select: no MLflow store at {tracking_uri[len('sqlite:///'):]}; train first or name select.sources")
        cl = client(tracking_uri)
        if sources is None:
            exp = cl.get_experiment_by_name(experiment)
            if exp is None:
                raise SophyInputError(f"select: no MLflow experiment {experiment!r} in {tracking_uri}; train first or name sources")
            for r in cl.search_runs([exp.experiment_id], filter_string="tags.`sophy.run_dir` != ''"):
                runs.append((r.info.run_name or r.info.run_id[:8], Path(r.data.tags["sophy.run_dir"]), r.info.run_id))
        else:
            for s in sources:
                if re.fullmatch(r"[0-9a-f]{32}", str(s)):
                    r = cl.get_run(str(s))
                    runs.append((r.info.run_name or s[:8], Path(r.data.tags.get("sophy.run_dir", "")), r.info.run_id))
    for label, run_dir, run_id in runs:
        for p in _epoch_checkpoints(run_dir, max_per_run):
            found.append((f"{label}/{p.parent.name}", p, run_id))
    for s in sources or []:
        if re.fullmatch(r"[0-9a-f]{32}", str(s)):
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
            policy = Policy.from_checkpoint(path)
        except CheckpointError as exc:
            warn(f"skipped: {exc}")
            continue
        base, k = name, 2
        while name in names:
            name, k = f"{base}#{k}", k + 1
        names.add(name)
        out.append(Candidate(name, Path(path), policy, run_id))
    return out
