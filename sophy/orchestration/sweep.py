"""Hydra sweep jobs as Ray tasks, side by side where the CPUs allow (the ``sophy_ray`` launcher's
engine; the plugin in ``hydra_plugins/sophy_ray_launcher`` hands its jobs here)."""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from typing import Any


def connect(address: str | None, num_cpus: float | None) -> None:
    """Join the cluster at ``address`` (``auto``: the ``ray start --head`` one), or start a local
    one with ``num_cpus``; nothing if this process is connected already."""
    import ray

    if ray.is_initialized():
        return
    if address:
        ray.init(address=address, log_to_driver=True)
    else:
        ray.init(address="local", num_cpus=num_cpus, include_dashboard=False, log_to_driver=True)


def run_jobs(job: Callable[[Any], Any], payloads: Sequence[Any], cpus: Sequence[float], env: dict[str, str],
             address: str | None = None, num_cpus: float | None = None) -> list[tuple[Any, float, float]]:
    """``job(payload)`` for each payload as a Ray task of ``cpus[i]`` CPUs, all submitted at once,
    with ``env`` set in the task's process and this process's working directory. Returns
    ``(result, start, end)`` per payload, in order (wall-clock seconds since the epoch); a task
    whose worker died gives ``(the Ray error, nan, nan)``."""
    import ray

    connect(address, num_cpus)
    cwd = os.getcwd()

    def sweep_job(payload: Any) -> tuple[Any, float, float]:
        os.environ.update(env)
        os.chdir(cwd)
        start = time.time()
        result = job(payload)
        return result, start, time.time()

    remote = ray.remote(sweep_job)
    futures = [remote.options(num_cpus=c, max_retries=0).remote(p) for p, c in zip(payloads, cpus)]
    out = []
    for future in futures:  # one job's crash (its worker died) loses no other job's result
        try:
            out.append(ray.get(future))
        except ray.exceptions.RayError as exc:
            out.append((exc, float("nan"), float("nan")))
    return out
