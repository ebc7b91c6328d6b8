"""Hydra sweep jobs as Ray tasks, side by side where the CPUs allow (the ``sophy_ray`` launcher's
engine; the plugin in ``hydra_plugins/sophy_ray_launcher`` hands its jobs here)."""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from typing import Any


def run_jobs(job: Callable[[Any], Any], payloads: Sequence[Any], cpus: Sequence[float], env: dict[str, str],
             cluster: Any) -> list[tuple[Any, float, float]]:
    """``job(payload)`` for each payload as a Ray task of ``cpus[i]`` CPUs, all submitted at once,
    on the cluster that ``cluster`` (``address``, ``num_cpus``) names,
    with ``env`` set in the task's process and this process's working directory. Returns
    ``(result, start, end)`` per payload, in order (wall-clock seconds since the epoch); a task
    whose worker died gives ``(the Ray error, nan, nan)``."""
    import ray

    from sophy.orchestration.ray_runner import start_ray

    start_ray(cluster, log_to_driver=True)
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
