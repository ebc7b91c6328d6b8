"""The train config as typed objects: every group validated, every unknown key an error.

Hydra composes ``conf/train.yaml``; :func:`build_run_spec` turns the result into a
:class:`RunSpec` (dataclasses from each layer) and raises :class:`SophyInputError` with a one-line
reason on a typo (``algo.gama``), a bad value (``algo.gamma=2``) or an unknown name.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sophy.agent.config import QRSACConfig
from sophy.agent.precision import resolve_precision
from sophy.core.config import from_mapping
from sophy.core.errors import SophyInputError
from sophy.env.config import EnvConfig
from sophy.env.rewards import RewardConfig
from sophy.learner.trainer import TrainerConfig
from sophy.orchestration.config import ClusterConfig
from sophy.orchestration.run_session import RunSpec
from sophy.replay import ReplayConfig
from sophy.scenarios.opponents import OpponentsConfig
from sophy.scenarios.spec import ScenarioMix
from sophy.scenarios.tasks import DEMO_TABLE
from sophy.sim.car import car_from_dict
from sophy.sim.reference import reference_lap
from sophy.sim.track_io import build_track

TOP_KEYS = {"track", "car", "reward", "scenarios", "algo", "replay", "trainer", "opponents", "cluster", "mlflow",
            "env", "seed", "resume", "run_name"}


@dataclass
class MlflowConfig:
    tracking_uri: str | None = None
    experiment: str | None = None
    log_models: bool = False


def build_run_spec(cfg: dict[str, Any], run_dir: Path, resume: Path | None = None) -> tuple[RunSpec, MlflowConfig]:
    unknown = sorted(set(cfg) - TOP_KEYS)
    if unknown:
        raise SophyInputError(f"unknown top-level key(s) {', '.join(unknown)}")
    track_cfg = dict(cfg["track"])
    track_cfg.pop("defaults", None)
    track = build_track(track_cfg, track_cfg.get("name"))
    car = car_from_dict(dict(cfg["car"]), cfg["car"].get("name"))
    reward = RewardConfig.from_dict(dict(cfg["reward"]))
    mix = ScenarioMix.from_dict(dict(cfg["scenarios"]))
    if any(s.section and s.section.startswith("@") for s in mix.scenarios):
        mix = mix.for_track(track, reference_lap(track, car).speed)
    mix.check_sections(track.section_names())
    algo = QRSACConfig.from_dict(dict(cfg["algo"]))
    opponents = from_mapping(OpponentsConfig, cfg["opponents"], "opponents")
    if opponents.policies:
        from sophy.reports.run_store import local_path

        tracking = (cfg.get("mlflow") or {}).get("tracking_uri")
        opponents.policies = [{**p, "path": local_path(str(p["uri"]), tracking)} for p in opponents.policies]
    spec = RunSpec(
        track=track, car=car, reward=reward, mix=mix, algo=algo,
        replay=from_mapping(ReplayConfig, cfg["replay"], "replay"),
        trainer=from_mapping(TrainerConfig, cfg["trainer"], "trainer"),
        opponents=opponents,
        cluster=from_mapping(ClusterConfig, cfg["cluster"], "cluster"),
        env=from_mapping(EnvConfig, cfg["env"], "env"),
        run_dir=run_dir, seed=int(cfg.get("seed", 0)), resume=resume, config=cfg,
    )
    spec.cluster.colocate = resolve_colocate(spec.cluster, spec.algo)
    if spec.algo.threads is None:
        spec.algo.threads = learner_threads(spec.cluster)
    if spec.trainer.demo and DEMO_TABLE in mix.shares:
        raise SophyInputError(f"scenarios: a scenario may not be named {DEMO_TABLE!r} while trainer.demo_share > 0")
    if spec.trainer.eval_worlds > spec.cluster.worlds_per_worker:
        raise SophyInputError(f"trainer.eval_worlds={spec.trainer.eval_worlds} exceeds cluster.worlds_per_worker="
                              f"{spec.cluster.worlds_per_worker}: one worker runs every world of an eval")
    if spec.trainer.init_from:
        _check_init_from(spec)
    if not isinstance(cfg.get("seed", 0), int):
        raise SophyInputError("seed must be an integer")
    return spec, from_mapping(MlflowConfig, cfg["mlflow"], "mlflow")


def resolve_colocate(cluster: ClusterConfig, algo: QRSACConfig) -> bool:
    """``cluster.colocate`` as a bool. ``auto``: the learner takes turns with the rollout on a
    local Ray cluster of at most 2 CPUs where its matmuls run in fp32, and sits beside rollout
    actors everywhere else (measured on 2 cores in docs/speed.md: in fp32 the update's second
    thread is worth more than the rollout's core; in bf16 on AMX it is not)."""
    if isinstance(cluster.colocate, bool):
        return cluster.colocate
    local = cluster.runner == "ray" and not (cluster.address or os.environ.get("RAY_ADDRESS"))
    small = cluster.num_cpus is not None and cluster.num_cpus <= 2
    return local and small and resolve_precision(algo.precision, warn=lambda m: None) == "fp32"


def learner_threads(cluster: ClusterConfig) -> int:
    """The learner's torch threads when ``algo.threads`` is null: its own CPUs. On Ray with
    rollout actors, ``cluster.cpus_learner`` (at least 1): a second thread on a core a rollout
    actor holds stalls every op of the update (on 2 cores, in training, 44 updates/s with 2
    threads against 53 with 1; docs/speed.md). Where the rollout takes turns with the learner
    (``cluster.colocate``, or in-process), all the CPUs."""
    if cluster.runner == "ray" and cluster.colocate:  # the workers take turns in the learner actor
        return max(1, int(cluster.cpus_learner + cluster.rollout_workers * cluster.cpus_per_worker))
    if cluster.runner == "ray":
        return max(1, int(cluster.cpus_learner))
    return max(1, int(cluster.num_cpus or os.cpu_count() or 1))


def _check_init_from(spec: RunSpec) -> None:
    """``trainer.init_from`` must be a loadable checkpoint whose networks fit this run's; the
    path is made absolute, as Ray actors run elsewhere."""
    from sophy.agent.qr_sac import load_checkpoint
    from sophy.env.features import FeatureSpec
    from sophy.learner.trainer import check_warm_start

    text = str(spec.trainer.init_from)
    if text.startswith(("models:/", "runs:/")):
        from sophy.reports.run_store import local_path

        text = local_path(text, (spec.config.get("mlflow") or {}).get("tracking_uri"))
    path = Path(text).expanduser().resolve()
    state = load_checkpoint(path)
    check_warm_start(state, FeatureSpec.default(spec.env.features, spec.car).size, spec.algo, spec.trainer.init_from)
    spec.trainer.init_from = str(path)


def flat_params(cfg: dict[str, Any], prefix: str = "") -> dict[str, str]:
    """The config flattened to ``a.b.c: value`` strings for MLflow (track geometry left out)."""
    out: dict[str, str] = {}
    for key, value in cfg.items():
        name = f"{prefix}{key}"
        if name in ("track.geometry", "track.defaults"):
            continue
        if isinstance(value, dict):
            out.update(flat_params(value, f"{name}."))
        else:
            out[name] = str(value)[:500]
    return out
