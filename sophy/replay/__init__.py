"""Replay: per-scenario N-step tables and the stratified sampler (layer 3)."""

from sophy.replay.buffer import MultiTableReplay, ReplayConfig
from sophy.replay.nstep import NStepWriter
from sophy.replay.sampler import StratifiedSampler, largest_remainder
from sophy.replay.table import ReplayTable

__all__ = [
    "MultiTableReplay",
    "NStepWriter",
    "ReplayConfig",
    "ReplayTable",
    "StratifiedSampler",
    "largest_remainder",
]
