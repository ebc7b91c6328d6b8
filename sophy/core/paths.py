"""Where sophy finds its configs and writes its outputs."""

from __future__ import annotations

import os
from pathlib import Path

#: The repository's ``conf/`` folder (Hydra's config root; tracks and cars are data here).
CONF_DIR = Path(__file__).resolve().parents[2] / "conf"


def runs_dir() -> Path:
    """The folder for every run output (Hydra dirs, MLflow store, checkpoints, plots, caches).

    ``$SOPHY_RUNS_DIR`` wins; otherwise ``runs/`` under the current directory. Always absolute,
    because Ray actors on an existing cluster run in the cluster's working directory.
    """
    root = Path(os.environ.get("SOPHY_RUNS_DIR", "runs")).expanduser()
    return root.resolve()


def write_cache_text(path: Path, text: str) -> bool:
    """Write a cache file whole or not at all (a temporary file of this process, then a rename,
    so that a reader or a second writer never sees half of it); whether it was written. A
    read-only folder is no error: the cache is rebuilt next time."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        tmp.write_text(text)
        tmp.replace(path)
        return True
    except OSError:
        return False


def writable_runs_dir() -> Path:
    """:func:`runs_dir`, checked: it exists or can be made, and files can be written in it.

    Raises SophyInputError with one line otherwise; makes nothing when it fails.
    """
    from sophy.core.errors import SophyInputError

    root = runs_dir()
    existing = root
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise SophyInputError(f"runs directory {root}: {existing} is not a folder (set SOPHY_RUNS_DIR)")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise SophyInputError(f"runs directory {root}: {existing} is not writable (set SOPHY_RUNS_DIR)")
    return root


#: The real circuits shipped with the repository: Monza, Suzuka, Silverstone and Spa, the TUM
#: racetrack-database's files unmodified (LGPL-3.0, a separate work read as data; the folder's
#: NOTICE and LICENSE.LGPL-3.0 say so). The named tracks (``conf/track/monza.yaml``, ...) read them.
SHIPPED_CIRCUITS_DIR = Path(__file__).resolve().parents[2] / "circuits"

#: The rest of the TUM racetrack-database, which ``sophy tracks fetch`` downloads (docs/tracks.md).
CIRCUITS_URL = "https://raw.githubusercontent.com/TUMFTM/racetrack-database/master/tracks/{name}.csv"


def circuits_dir() -> Path:
    """Where fetched circuits' CSVs are kept: ``$SOPHY_CIRCUITS_DIR``, else ``circuits/`` under
    :func:`runs_dir`. Always absolute."""
    env = os.environ.get("SOPHY_CIRCUITS_DIR")
    return Path(env).expanduser().resolve() if env else runs_dir() / "circuits"
