"""``sophy compare SWEEP_FOLDER | PARENT | RUN RUN...``: training runs side by side, from MLflow.

Prints the runs' differing params against their eval figures (first clean lap, best ratio at
fixed minutes, consistency, updates/s), then the medians per setting over seeds; overlays the
learning curves in one plot. The table and the plot go under ``runs/compare/<stamp>/`` and, for
a multirun parent, to that parent run's artifacts.
"""

from __future__ import annotations

import time
from pathlib import Path

from sophy.cli.args import Parser
from sophy.core.errors import SophyInputError
from sophy.core.paths import runs_dir


def _minutes(text: str) -> tuple[float, ...]:
    try:
        marks = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise SophyInputError(f"--at: {text!r} is not a comma-separated list of minutes") from None
    if not marks or any(m <= 0 for m in marks):
        raise SophyInputError("--at: minutes must be > 0")
    return marks


def run(argv: list[str]) -> int:
    parser = Parser(prog="sophy compare", description="compare MLflow training runs side by side")
    parser.add_argument("runs", nargs="+", help="a sweep's folder (runs/multirun/<stamp>), its parent run id, or two or more run ids")
    parser.add_argument("--at", default="10,20,30", help="minutes at which to read the best ratio (default 10,20,30)")
    parser.add_argument("--tracking-uri", default=None, help="default: sqlite under runs/")
    args = parser.parse_args(argv)
    marks = _minutes(args.at)
    from sophy.reports import compare, run_store

    import pandas as pd

    uri = run_store.tracking_uri(args.tracking_uri)
    if uri.startswith("sqlite:///") and not Path(uri.removeprefix("sqlite:///")).is_file():
        raise SophyInputError(f"compare: no MLflow store at {uri.removeprefix('sqlite:///')}")
    client = run_store.client(uri)
    result = compare.compare_runs(client, args.runs, marks)
    folder = runs_dir() / "compare" / time.strftime("%Y-%m-%d_%H-%M-%S")
    paths = compare.write(result, folder)
    with pd.option_context("display.width", 200, "display.max_columns", 50, "display.float_format", "{:.3f}".format):
        print(result.table.to_string(index=False))
        print()
        print("median over seeds, per setting:")
        print(result.by_setting.to_string(index=False))
    if result.parent_id is not None:
        for p in paths:
            client.log_artifact(result.parent_id, str(p), "compare")
        print(f"logged to the parent run {result.parent_id} (artifacts: compare/)")
    print(f"table and plot: {folder}")
    return 0
