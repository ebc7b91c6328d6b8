"""Resuming a run from its folder alone: the run's own config with only the safe overrides, and
the newest checkpoint that loads (``sophy train resume=<run folder | MLflow run id>``)."""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from sophy.core.errors import CheckpointError, SophyInputError

#: What a resumed run may change: its time limits and the cluster's size.
RESUME_SAFE = (
    "trainer.max_minutes", "trainer.max_epochs", "cluster.runner", "cluster.address", "cluster.num_cpus",
    "cluster.rollout_workers", "cluster.cpus_per_worker", "cluster.cpus_learner", "algo.threads",
    "cluster.rollout_niceness", "cluster.colocate",
    "cluster.max_restarts",
)


def override_key(override: str) -> str:
    return override.split("=", 1)[0].lstrip("+~")




def resumed_config(run_dir: Path, overrides: list[str]) -> dict[str, Any]:
    """The run's own composed config (its ``config.yaml``) with the safe overrides on top."""
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    path = run_dir / "config.yaml"
    if not path.is_file():
        raise CheckpointError(f"resume: {run_dir} has no config.yaml")
    rest = [o for o in overrides if override_key(o) != "resume" and not o.startswith("-")
            and not override_key(o).startswith("hydra.")]
    unsafe = [o for o in rest if override_key(o) not in RESUME_SAFE]
    if unsafe:
        raise SophyInputError(f"resume: {unsafe[0]!r} would change the run; a resumed run may change only "
                              f"{', '.join(RESUME_SAFE)}")
    try:
        cfg = OmegaConf.load(path)
        cfg.merge_with(OmegaConf.from_dotlist([o.lstrip("+") for o in rest]))
        cfg.resume = str(run_dir)
        return OmegaConf.to_container(cfg, resolve=True)
    except (OmegaConfBaseException, ValueError) as exc:
        raise SophyInputError(f"resume: {path}: {str(exc).splitlines()[0]}") from None


def newest_loadable(run_dir: Path, warn=None) -> Path:
    """``latest``, or when it cannot be read the newest intact ``epoch_NNNN`` (one warning)."""
    from sophy.agent.qr_sac import load_checkpoint

    ckpts = run_dir / "checkpoints"
    candidates = [ckpts / "latest" / "checkpoint.pt"] + sorted(ckpts.glob("epoch_*/checkpoint.pt"), reverse=True)
    first_error = None
    for path in candidates:
        if not path.is_file():
            continue
        try:
            load_checkpoint(path)
        except CheckpointError as exc:
            first_error = first_error or str(exc)
            continue
        if first_error and warn:
            warn(f"warning: {first_error}; resuming from {path.parent.name}")
        return path
    raise CheckpointError(first_error or f"resume: {run_dir} has no checkpoint")


def resolve_resume(resume: Any, warn=None, find_run: Callable[[str], Path] | None = None,
                   ) -> tuple[Path | None, Path | None, str | None]:
    """(checkpoint, run folder, MLflow run id) for ``resume=<run folder | MLflow run id>``;
    ``find_run(run_id)`` gives a recorded run's folder (the CLI looks it up in MLflow)."""
    if resume in (None, "", "null"):
        return None, None, None
    text = str(resume)
    path = Path(text).expanduser()
    if path.is_dir():
        run_dir = path.resolve()
        ckpt = newest_loadable(run_dir, warn)
        run_id = None
        meta = run_dir / "run.json"
        if meta.is_file():
            run_id = json.loads(meta.read_text()).get("mlflow_run_id")
        return ckpt, run_dir, run_id
    if re.fullmatch(r"[0-9a-f]{32}", text):
        if find_run is None:
            raise CheckpointError(f"resume: {text} looks like an MLflow run id, but no run store was given")
        try:
            run_dir = find_run(text)
        except SophyInputError as exc:
            raise CheckpointError(f"resume: {exc}") from None
        if not str(run_dir) or str(run_dir) == ".":
            raise CheckpointError(f"resume: MLflow run {text} has no sophy.run_dir tag")
        return resolve_resume(str(run_dir), warn)[0], Path(run_dir), text
    raise CheckpointError(f"resume: {text!r} is neither a run folder nor an MLflow run id")


# ---------------------------------------------------------------------- the job
