"""Map a function over items on Ray workers (one CPU each), keeping the order of the items."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any


def parallel_map(fn: Callable[[Any], Any], items: Sequence[Any], num_cpus: float | None = None, address: str | None = None) -> list:
    import ray

    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
    remote = ray.remote(num_cpus=1)(lambda x: fn(x))
    return ray.get([remote.remote(x) for x in items])
