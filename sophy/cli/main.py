"""The ``sophy`` command: a dispatcher over subcommands.

``sophy SUBCOMMAND ...`` pops the subcommand and hands the rest of the arguments to it. Commands
configured by Hydra (``train``, ``select``) keep Hydra's own parser, so ``-m``, ``--cfg`` and
``--help`` work; the dispatcher only translates a few friendly flags into overrides.
Bad input is reported as ``error: ...`` on one line with exit code 2.
"""

from __future__ import annotations

import sys

from sophy.core.errors import SophyInputError

USAGE = """usage: sophy COMMAND [args]

commands:
  tracks list              each track's name, length, default car and reference lap
  tracks show NAME|CSV     sections, reference laps per car, and a PNG map under runs/
  env describe [--track T] the observation features (name, slice, range) and the reward table
  train [overrides]        mixed-scenario QR-SAC training (Hydra: -m sweeps, --cfg job, --help)
                           e.g. sophy train track=sarthe | experiment=smoke | resume=<run dir or id>
  select [--round-robin] [overrides]
                           Pareto filter, n-athlon, round robin; the champion alias in MLflow
                           e.g. sophy select --round-robin experiment=smoke
  race ENTRY... [--track T] [--laps N]
                           race checkpoints and the built-in AI ('ai'); replay, GIF and plots
  laps CHECKPOINT|RUN [--against teacher]
                           one flying lap beside the teacher's and the reference's: speed, gap, sections
  compare PARENT | RUN RUN... [--at 10,20,30]
                           runs side by side: differing params against eval figures, and curves
  ui [--port P]            the MLflow UI on the local store (runs/mlflow.db)
"""


#: Commands that write under the runs directory, which is checked before they start.
WRITERS = ("train", "select", "race", "tracks", "compare", "laps")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(USAGE)
        return 0
    command, rest = argv[0], argv[1:]
    try:
        if command in WRITERS and not any(a in ("--help", "-h", "--cfg", "-c", "--info", "-i") for a in rest):
            from sophy.core.paths import writable_runs_dir

            writable_runs_dir()
        if command == "tracks":
            from sophy.cli.tracks import run

            return run(rest)
        if command == "train":
            from sophy.cli.train import run

            return run(rest)
        if command == "select":
            from sophy.cli.select import run

            return run(rest)
        if command == "race":
            from sophy.cli.race import run

            return run(rest)
        if command == "laps":
            from sophy.cli.laps import run

            return run(rest)
        if command == "compare":
            from sophy.cli.compare import run

            return run(rest)
        if command == "ui":
            from sophy.cli.ui import run

            return run(rest)
        if command == "env":
            from sophy.cli.env import run

            return run(rest)
        raise SophyInputError(f"unknown command {command!r}; see 'sophy --help'")
    except SophyInputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
