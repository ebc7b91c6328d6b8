"""``sophy select [--round-robin] [overrides]``: choose the champion among training checkpoints.

Stages (docs/paper.md §7): the single-race filter to the Pareto frontier, the n-athlon of skill
tests in one ranked table, the committee's include/exclude lists, and (with ``--round-robin``)
a policy-v-policy tournament with team scoring. Everything lands in one MLflow run of the
track's experiment: the tables (CSV and HTML), the plots, and a registered model version per
candidate with the alias ``champion`` on the winner. Load the champion with::

    from sophy.reports.run_store import local_path
    from sophy.scenarios.hybrid import load_driver
    driver = load_driver(local_path("models:/sophy-<track>@champion"))   # the hybrid of a proposal run
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

from sophy.cli.hydra_entry import discard_job_dir
from sophy.core.errors import SophyInputError
from sophy.core.paths import runs_dir

FRIENDLY = {"--round-robin": "select.round_robin=true"}


def _features_of(cands):
    from sophy.agent.qr_sac import load_checkpoint
    from sophy.core.config import from_mapping
    from sophy.env.features import FeatureConfig

    configs = {}
    for c in cands:
        extra = load_checkpoint(c.path).get("extra", {})
        feats = ((extra.get("config") or {}).get("env") or {}).get("features")
        configs[c.name] = from_mapping(FeatureConfig, feats, "features") if feats else FeatureConfig()
    return configs


def build(container: dict):
    from sophy.core.config import from_mapping
    from sophy.env.rewards import RewardConfig
    from sophy.selection.config import SelectConfig
    from sophy.sim.car import car_from_dict
    from sophy.sim.track_io import build_track

    track_cfg = dict(container["track"])
    track_cfg.pop("defaults", None)
    track = build_track(track_cfg, track_cfg.get("name"))
    car = car_from_dict(dict(container["car"]), container["car"].get("name"))
    reward = RewardConfig.from_dict(dict(container["reward"]))
    cfg = from_mapping(SelectConfig, container["select"], "select")
    double = cfg.double_points if cfg.double_points is not None else bool(track_cfg.get("double_points", False))
    return track, car, reward, cfg, double


def validate(overrides: list[str]) -> None:
    from sophy.cli.hydra_entry import compose_checked

    build(compose_checked("select", [overrides])[0])


def _log_tables(sink, tables: dict, plot_paths: list, out_dir: Path) -> None:
    """Each table as CSV and HTML in the job folder and the MLflow run, and the plots."""
    for name, table in tables.items():
        table.to_csv(out_dir / f"{name}.csv", index=False)
        (out_dir / f"{name}.html").write_text(table.to_html(index=False, float_format=lambda v: f"{v:.3f}"))
        sink.log_artifact(out_dir / f"{name}.csv", "tables")
        sink.log_artifact(out_dir / f"{name}.html", "tables")
    for p in plot_paths:
        sink.log_artifact(p, "plots")


def run_job(cfg) -> None:
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf

    from sophy.reports import run_store
    from sophy.reports import selection_report as plots
    from sophy.selection.candidates import discover, load_candidates, needs_run_store
    from sophy.selection.pipeline import run_selection
    from sophy.selection.stages import Arena

    container = OmegaConf.to_container(cfg, resolve=True)
    try:
        track, car, reward, scfg, double = build(container)
        configured = container["mlflow"].get("tracking_uri")
        uri = configured or f"sqlite:///{runs_dir() / 'mlflow.db'}"  # made only once there is a winner to log
        experiment = scfg.experiment or container["mlflow"].get("experiment") or track.name
        query = run_store.MlflowRunQuery(uri) if needs_run_store(scfg.sources) else None
        found = discover(scfg.sources, experiment, scfg.max_per_run, query)
    except SophyInputError as exc:
        discard_job_dir()
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    cands, feats = _same_features(load_candidates(found))
    if not cands:
        discard_job_dir()
        print("error: no loadable candidate checkpoint", file=sys.stderr)
        raise SystemExit(2)
    uri = run_store.tracking_uri(configured)
    out_dir = Path(HydraConfig.get().runtime.output_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    cl = run_store.client(uri)
    exp_id = run_store.ensure_experiment(cl, experiment)
    tags = {"sophy.kind": "select", "sophy.select_dir": str(out_dir)}
    with run_store.tracked_run(cl, exp_id, f"select-{out_dir.name}", tags) as tracked:
        sink, run_id = tracked.sink, tracked.run_id
        say = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731
        arena = Arena(track, car, reward, feats[cands[0].name], scfg.start.rolling, scfg.start.retire_after_s,
                      scfg.stewards)
        say(f"sophy select: {len(cands)} candidates on {track.name} / {car.name}")
        sel = run_selection(arena, cands, scfg, double, _mapper(scfg), say)
        tables, chosen, winner = sel.tables, sel.chosen, sel.winner
        plot_paths = plots.selection_plots(sel, [t.name for t in scfg.nathlon], out_dir, track)
        sink(_steward_metrics(tables), 0)
        if sel.round_robin is not None:
            standings = sel.round_robin["standings"]
            sink({f"round_robin.points.{_safe(n)}": float(p) for n, p in zip(standings["candidate"], standings["points"])}, 0)
        _log_tables(sink, tables, plot_paths, out_dir)
        sink.log_params({"track": track.name, "car": car.name, "candidates": str(len(cands)),
                         "round_robin": str(scfg.round_robin), "winner": winner,
                         "no_clean_lap": str(sel.no_clean_lap)})
        versions = {}
        if scfg.register:
            versions = run_store.register_models(cl, run_id, scfg.model_name or f"sophy-{track.name}",
                                                 [(c.name, c.path) for c in cands], winner, sink)
        (out_dir / "selection.json").write_text(json.dumps({"winner": winner, "chosen": chosen, "run_id": run_id,
                                                            "model_versions": versions}, indent=1))
    _print_outcome(sel, scfg, track, versions, out_dir, run_id, uri)


def _same_features(cands):
    """The candidates trained with the first one's features (the others are skipped, said so),
    and each candidate's features."""
    feats = _features_of(cands)
    keep = []
    for c in cands:
        if feats[c.name] != feats[cands[0].name]:
            print(f"skipped: {c.name}: trained with other features than {cands[0].name}", file=sys.stderr)
        else:
            keep.append(c)
    return keep, feats


def _print_outcome(sel, scfg, track, versions: dict, out_dir: Path, run_id: str, uri: str) -> None:
    ranked, tables, winner = sel.ranked, sel.tables, sel.winner
    print(ranked[["rank", "candidate", "overall", "best_lap_s", "off_course_s", "at_fault_collisions", "penalties",
                  "warnings"]].to_string(index=False))
    if "standings" in tables:
        print(tables["standings"].to_string(index=False))
    print(f"champion: {winner}")
    if sel.no_clean_lap:
        print("  no candidate drove a clean lap in the filter races: the champion was chosen without one")
    if versions:
        model = scfg.model_name or f"sophy-{track.name}"
        print(f"  registered as models:/{model}@champion (version {versions[winner]})")
    print(f"  tables and plots: {out_dir}")
    print(f"  MLflow run: {run_id} ({uri})")


def _steward_metrics(tables) -> dict[str, float]:
    """The stewards' figures per candidate: the filter races' means and, with a round robin,
    its totals (``filter.penalties.<name>``, ``round_robin.warnings.<name>``, ...)."""
    out = {}
    for stage, table in (("filter", tables["filter"]), ("round_robin", tables.get("standings"))):
        if table is None:
            continue
        for key in ("penalties", "penalty_s", "warnings", "at_fault_collisions"):
            out.update({f"{stage}.{key}.{_safe(n)}": float(v) for n, v in zip(table["candidate"], table[key])})
    return out


def _mapper(scfg):
    """Races in-process, or spread over Ray workers with ``select.parallel=true``."""
    if not scfg.parallel:
        return lambda fn, items: [fn(x) for x in items]
    import os

    from sophy.orchestration.parallel import parallel_map

    return lambda fn, items: parallel_map(fn, items, num_cpus=None if os.environ.get("RAY_ADDRESS") else 2,
                                     address=os.environ.get("RAY_ADDRESS"))


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name)


def run(argv: list[str]) -> int:
    from sophy.cli.hydra_entry import expand_track_path, overrides_of, passthrough, run_hydra

    argv = expand_track_path([FRIENDLY.get(a, a) for a in argv])
    if not passthrough(argv):
        validate(overrides_of(argv))
    return run_hydra("select", "sophy select", argv, run_job)
