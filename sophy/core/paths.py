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
