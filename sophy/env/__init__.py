"""The race environment (layer 2): features, rewards, delays, the batched and gymnasium APIs.

``sophy.env.RaceParallelEnv`` (PettingZoo) and ``sophy.env.BatchedRace`` are imported on first
use, so that importing a submodule does not import PettingZoo.
"""

_LAZY = {"RaceParallelEnv": "sophy.env.pettingzoo_env", "BatchedRace": "sophy.env.batched_race"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'sophy.env' has no attribute {name!r}")


__all__ = list(_LAZY)
