"""Running a ``@hydra.main`` job from the dispatcher, and composing a config to check overrides."""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

from sophy.core.errors import SophyInputError
from sophy.core.paths import CONF_DIR

#: Hydra's own flags: with one of these the dispatcher validates nothing and lets Hydra answer.
HYDRA_FLAGS = {"--help", "-h", "--hydra-help", "--cfg", "-c", "--info", "-i", "--shell-completion", "-sc"}


def expand_track_path(argv: list[str]) -> list[str]:
    """``track=<file>.csv`` becomes the ``csv`` track config with that file and its name
    (``track=csv track.geometry.csv=/abs/Suzuka.csv track.name=suzuka``), and so does
    ``track=austin`` for a TUM circuit ``sophy tracks fetch`` downloaded; other args pass."""
    from pathlib import Path

    from sophy.sim.track_io import fetched_circuit, not_fetched

    out = []
    for a in argv:
        key, _, value = a.partition("=")
        fetched = None
        if key == "track" and not (CONF_DIR / "track" / f"{value}.yaml").is_file():
            if why := not_fetched(value):
                raise SophyInputError(why)
            fetched = fetched_circuit(value)
        if key == "track" and (value.lower().endswith(".csv") or fetched is not None):
            path = fetched or Path(value).expanduser().resolve()
            if not path.is_file():
                raise SophyInputError(f"track file {value!r} not found")
            out += ["track=csv", f"track.geometry.csv={path}", f"track.name={path.stem.lower()}"]
        else:
            out.append(a)
    return out


#: Hydra's flags that take a value (``--config-dir DIR`` or ``--config-dir=DIR``).
VALUE_FLAGS = {"--config-path", "-cp", "--config-name", "-cn", "--config-dir", "-cd", "--experimental-rerun"}


def overrides_of(argv: list[str]) -> list[str]:
    """The config overrides in a command line: flags and their values dropped, and each
    ``--config-dir DIR`` turned into the ``hydra.searchpath`` entry it stands for, so a
    composition made to check the overrides finds the user's own config groups."""
    out, extra = [], []
    it = iter(argv)
    for a in it:
        flag, eq, value = a.partition("=")
        if flag in VALUE_FLAGS:
            value = value if eq else next(it, "")
            if flag in ("--config-dir", "-cd") and value:
                from pathlib import Path

                extra.append(f"file://{Path(value).expanduser().resolve()}")
        elif not a.startswith("-"):
            out.append(a)
    if extra:
        out = _with_searchpath(out, extra)
    return out


def _with_searchpath(overrides: list[str], dirs: list[str]) -> list[str]:
    """Add ``dirs`` to the ``hydra.searchpath`` override (or make one)."""
    rest = [o for o in overrides if not o.startswith("hydra.searchpath=")]
    given = [o.split("=", 1)[1].strip().strip("[]") for o in overrides if o.startswith("hydra.searchpath=")]
    entries = [e for g in given for e in g.split(",") if e] + dirs
    return [*rest, f"hydra.searchpath=[{','.join(entries)}]"]


def passthrough(argv: list[str]) -> bool:
    return any(a.split("=")[0] in HYDRA_FLAGS for a in argv)


def compose_checked(config_name: str, combos: list[list[str]]) -> list[dict[str, Any]]:
    """Each override list composed and resolved; a Hydra or OmegaConf error becomes a
    one-line :class:`SophyInputError`. ``hydra.*`` overrides but ``hydra.searchpath`` are left
    to Hydra."""
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    out = []
    with initialize_config_dir(str(CONF_DIR), version_base="1.3", job_name="validate"):
        for combo in combos:
            # Hydra's own settings are left to Hydra, but for the search path: user config folders.
            plain = [o for o in combo if not o.lstrip("+~").startswith("hydra.") or o.startswith("hydra.searchpath=")]
            try:
                out.append(OmegaConf.to_container(compose(config_name, overrides=plain), resolve=True))
            except (HydraException, OmegaConfBaseException) as exc:
                text = str(exc).strip().splitlines()
                raise SophyInputError(text[0] if text else type(exc).__name__) from None
    return out


def run_hydra(config_name: str, prog: str, argv: list[str], job: Callable[[Any], Any]) -> int:
    """Call ``job(cfg)`` under ``@hydra.main`` with ``argv`` as Hydra's command line."""
    import hydra

    @hydra.main(config_path=str(CONF_DIR), config_name=config_name, version_base="1.3")
    def main(cfg) -> Any:
        return job(cfg)

    old = sys.argv
    sys.argv = [prog, *argv]
    try:
        main()
    finally:
        sys.argv = old
    return 0


def discard_job_dir() -> None:
    """Remove this Hydra job's output folder when it holds nothing but Hydra's own files (the
    ``.hydra`` folder and the job log): a command that fails leaves no folder behind."""
    import shutil
    from pathlib import Path

    from hydra.core.hydra_config import HydraConfig

    from sophy.core.paths import runs_dir

    out = Path(HydraConfig.get().runtime.output_dir).resolve()
    if out.is_dir() and all(p.name == ".hydra" or p.suffix == ".log" for p in out.iterdir()):
        shutil.rmtree(out, ignore_errors=True)
        root = runs_dir()
        for parent in (out.parent, root):  # runs/<command>/ and runs/ itself, if this made them
            if parent == root or parent.parent == root:
                try:
                    parent.rmdir()  # only when empty
                except OSError:
                    break
