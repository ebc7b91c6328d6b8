"""Errors that the CLI reports as one line with exit code 2 (bad user input)."""


class SophyInputError(ValueError):
    """Bad user input: an unknown name, a malformed file, an invalid config value.

    The CLI catches it, prints ``error: <message>`` on one line and exits with code 2,
    before anything expensive starts.
    """


class TrackError(SophyInputError):
    """A track that cannot be found or built."""


class CarError(SophyInputError):
    """A car spec that cannot be found or is invalid."""


class CheckpointError(SophyInputError):
    """A checkpoint that is missing or corrupt."""


class DivergenceError(RuntimeError):
    """Learning produced a non-finite or exploding value; the message says which and where."""
