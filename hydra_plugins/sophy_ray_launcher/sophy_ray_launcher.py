"""``hydra/launcher=sophy_ray``: each job of a ``-m`` sweep runs as a Ray task, side by side.

Each job is one Ray task of ``cluster.job_cpus`` CPUs (from the job's own config) on the
cluster that ``cluster`` names (``cluster=local``: a local cluster of ``cluster.num_cpus``
started here; ``cluster=ray``: the running ``ray start --head`` one). A job runs its training
in-process inside its task (``cluster.runner=inprocess`` unless the sweep sets a runner), so the
task's CPUs are all it uses. The MLflow store and the sweep's parent run are made here, once,
before any job starts; every job's run is nested under it. Results come back to Hydra as its
basic launcher returns them, in job order; each job's start and end are logged.
"""

import json
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hydra.core.config_store import ConfigStore
from hydra.core.singleton import Singleton
from hydra.core.utils import JobReturn, JobStatus, configure_log, filter_overrides, run_job, setup_globals
from hydra.plugins.launcher import Launcher
from hydra.types import HydraContext, TaskFunction
from omegaconf import DictConfig, OmegaConf, open_dict

log = logging.getLogger(__name__)


@dataclass
class SophyRayLauncherConf:
    _target_: str = "hydra_plugins.sophy_ray_launcher.sophy_ray_launcher.SophyRayLauncher"


ConfigStore.instance().store(group="hydra/launcher", name="sophy_ray", node=SophyRayLauncherConf, provider="sophy")


def _run_one(payload: tuple) -> JobReturn:
    """One job in a Ray worker: Hydra's globals as the parent had them, then Hydra's own
    ``run_job`` (the job's folder, its .hydra/ files, the callbacks)."""
    state, hydra_context, task_function, sweep_config = payload
    setup_globals()
    Singleton.set_state(state)
    from hydra.core.hydra_config import HydraConfig

    HydraConfig.instance().set_config(sweep_config)
    try:
        return run_job(hydra_context=hydra_context, task_function=task_function, config=sweep_config,
                       job_dir_key="hydra.sweep.dir", job_subdir_key="hydra.sweep.subdir")
    except SystemExit as exc:  # sophy's jobs exit 1 or 2 on a failed run or bad input
        return _failed(sweep_config, RuntimeError(f"job exited with code {exc.code}"))


def _failed(sweep_config: DictConfig, error: BaseException) -> JobReturn:
    ret = JobReturn(overrides=list(sweep_config.hydra.overrides.task), cfg=sweep_config,
                    hydra_cfg=sweep_config, status=JobStatus.FAILED)
    ret.return_value = error
    return ret


class SophyRayLauncher(Launcher):
    def __init__(self) -> None:
        super().__init__()
        self.config: DictConfig | None = None
        self.task_function: TaskFunction | None = None
        self.hydra_context: HydraContext | None = None

    def setup(self, *, hydra_context: HydraContext, task_function: TaskFunction, config: DictConfig) -> None:
        self.config, self.hydra_context, self.task_function = config, hydra_context, task_function

    def _sweep_configs(self, job_overrides: Sequence[Sequence[str]], initial_job_idx: int) -> list[DictConfig]:
        configs = []
        for idx, overrides in enumerate(job_overrides, start=initial_job_idx):
            overrides = list(overrides)
            if not any(o.split("=")[0].lstrip("+~") == "cluster.runner" for o in overrides):
                overrides.append("cluster.runner=inprocess")
            log.info(f"\t#{idx} : {' '.join(filter_overrides(overrides))}")
            sc = self.hydra_context.config_loader.load_sweep_config(self.config, overrides)
            with open_dict(sc):
                sc.hydra.job.id = idx
                sc.hydra.job.num = idx
            configs.append(sc)
        return configs

    def launch(self, job_overrides: Sequence[Sequence[str]], initial_job_idx: int) -> Sequence[JobReturn]:
        from sophy.orchestration.sweep import run_jobs
        from sophy.reports.run_store import SWEEP_PARENTS_ENV, finish_sweep_parents, sweep_parents

        setup_globals()
        configure_log(self.config.hydra.hydra_logging, self.config.hydra.verbose)
        sweep_dir = Path(str(self.config.hydra.sweep.dir))
        sweep_dir.mkdir(parents=True, exist_ok=True)
        log.info(f"Launching {len(job_overrides)} jobs as Ray tasks")
        configs = self._sweep_configs(job_overrides, initial_job_idx)
        parents = sweep_parents([_tracking(sc) for sc in configs], str(sweep_dir))
        payloads = [(Singleton.get_state(), self.hydra_context, self.task_function, sc) for sc in configs]
        cpus = [float(OmegaConf.select(sc, "cluster.job_cpus", default=1.0)) for sc in configs]
        done = run_jobs(_run_one, payloads, cpus, {SWEEP_PARENTS_ENV: json.dumps(parents)}, self.config.cluster)
        returns = []
        with open(sweep_dir / "launcher.jsonl", "a") as f:
            for sc, (ret, start, end) in zip(configs, done):
                if not isinstance(ret, JobReturn):  # its Ray worker died
                    ret = _failed(sc, ret)
                record = {"job": int(sc.hydra.job.num), "overrides": list(sc.hydra.overrides.task), "start": start,
                          "end": end, "status": ret.status.name}
                log.info(f"#{record['job']} {' '.join(record['overrides'])}: {_clock(start)} to {_clock(end)}, "
                         f"{ret.status.name}")
                f.write(json.dumps(record) + "\n")
                returns.append(ret)
        finish_sweep_parents(parents, all(r.status == JobStatus.COMPLETED for r in returns))
        return returns


def _tracking(sc: DictConfig) -> tuple[Any, str]:
    """The job's MLflow store and experiment name, as ``sophy train`` picks them."""
    return OmegaConf.select(sc, "mlflow.tracking_uri"), OmegaConf.select(sc, "mlflow.experiment") or str(sc.track.name)


def _clock(t: float) -> str:
    import time

    if math.isnan(t):
        return "?"
    return time.strftime("%H:%M:%S", time.localtime(t)) + f".{int(t % 1 * 10)}"
