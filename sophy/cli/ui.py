"""``sophy ui``: the MLflow UI on the local store (``runs/mlflow.db``)."""

from __future__ import annotations

import os
import sys

from sophy.cli.args import Parser
from sophy.reports.run_store import tracking_uri


def run(argv: list[str]) -> int:
    parser = Parser(prog="sophy ui")
    parser.add_argument("--port", type=int, default=5000)
    parser.add_argument("--tracking-uri", default=None, help="default: sqlite under runs/")
    args = parser.parse_args(argv)
    uri = tracking_uri(args.tracking_uri)
    print(f"MLflow UI for {uri} on http://127.0.0.1:{args.port}")
    os.execvp(sys.executable, [sys.executable, "-m", "mlflow", "ui", "--backend-store-uri", uri, "--port", str(args.port)])
    return 0
