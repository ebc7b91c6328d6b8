"""argparse for the non-Hydra subcommands, with errors as one-line input errors (exit 2)."""

from __future__ import annotations

import argparse

from sophy.core.errors import SophyInputError


class Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:
        raise SophyInputError(message)
