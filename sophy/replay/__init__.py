"""Replay: per-scenario N-step tables, the stratified sampler and the rate limiter (layer 3)."""

from sophy.replay.buffer import MultiTableReplay, ReplayConfig
from sophy.replay.limiter import RateLimiter
from sophy.replay.nstep import NStepWriter
from sophy.replay.sampler import StratifiedSampler, largest_remainder
from sophy.replay.table import ReplayTable

__all__ = [
    "MultiTableReplay",
    "NStepWriter",
    "RateLimiter",
    "ReplayConfig",
    "ReplayTable",
    "StratifiedSampler",
    "largest_remainder",
]
