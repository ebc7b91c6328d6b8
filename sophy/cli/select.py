"""``sophy select [--round-robin] [overrides]``: choose the champion among training checkpoints.

Stages (PAPER_NOTES §7): the single-race filter to the Pareto frontier, the n-athlon of skill
tests in one ranked table, the committee's include/exclude lists, and (with ``--round-robin``)
a policy-v-policy tournament with team scoring. Everything lands in one MLflow run of the
track's experiment: the tables (CSV and HTML), the plots, and a registered model version per
candidate with the alias ``champion`` on the winner. Load the champion with::

    from sophy.agent.policy import Policy
    from sophy.reports.run_store import local_path
    policy = Policy.from_checkpoint(local_path("models:/sophy-<track>@champion"))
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
    from sophy.agent.learning import load_checkpoint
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
    from sophy.sim.track import build_track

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


def run_job(cfg) -> None:
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf

    from sophy.reports import run_store
    from sophy.reports import selection_report as plots
    from sophy.selection.candidates import discover, load_candidates, needs_run_store
    from sophy.selection.stages import Arena, committee, filter_stage, nathlon_stage, round_robin_stage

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
    cands = load_candidates(found)
    feats = _features_of(cands)
    if cands:
        first = feats[cands[0].name]
        keep = []
        for c in cands:
            if feats[c.name] != first:
                print(f"skipped: {c.name}: trained with other features than {cands[0].name}", file=sys.stderr)
            else:
                keep.append(c)
        cands = keep
    if not cands:
        discard_job_dir()
        print("error: no loadable candidate checkpoint", file=sys.stderr)
        raise SystemExit(2)
    uri = run_store.tracking_uri(configured)
    out_dir = Path(HydraConfig.get().runtime.output_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    cl = run_store.client(uri)
    exp_id = run_store.ensure_experiment(cl, experiment)
    run = cl.create_run(exp_id, run_name=f"select-{out_dir.name}", tags={"sophy.kind": "select", "sophy.select_dir": str(out_dir)})
    run_id = run.info.run_id
    sink = run_store.MlflowSink(cl, run_id)
    status = "FAILED"
    try:
        say = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731
        arena = Arena(track, car, reward, feats[cands[0].name], scfg.start.rolling, scfg.start.retire_after_s)
        by_name = {c.name: c for c in cands}
        say(f"sophy select: {len(cands)} candidates on {track.name} / {car.name}")
        mapper = _mapper(scfg)
        filt = filter_stage(arena, cands, scfg, say, mapper)
        frontier = [by_name[n] for n in filt.loc[filt["pareto"], "candidate"]]
        if len(frontier) < scfg.top_k:  # a thin frontier is topped up with the next best filter results
            rest = filt.loc[~filt["pareto"]].sort_values(scfg.filter.minimize, na_position="last")
            frontier += [by_name[n] for n in rest["candidate"][: scfg.top_k - len(frontier)]]
        extra = [by_name[n] for n in scfg.include if n in by_name and by_name[n] not in frontier]
        ranked = nathlon_stage(arena, frontier + extra, scfg, say, mapper)
        ranked = ranked.merge(filt, on="candidate", how="left")
        chosen = committee(ranked, scfg)
        tables = {"filter": filt, "nathlon": ranked}
        winner = chosen[0] if chosen else ranked["candidate"].iloc[0]
        plot_paths = [plots.pareto_scatter(filt, out_dir / "pareto.png"),
                      plots.nathlon_heatmap(ranked, [t.name for t in scfg.nathlon], out_dir / "nathlon.png")]
        if scfg.round_robin and len(chosen) >= 2:
            qualifying = dict(zip(filt["candidate"], filt["best_lap_s"].fillna(1e9)))
            starter = None
            if scfg.starter.checkpoint:
                starter = load_candidates([("starter", Path(scfg.starter.checkpoint), None)])[0]
            rr = round_robin_stage(arena, by_name, chosen, scfg, qualifying, double, starter, say)
            tables.update(standings=rr["standings"], cross=rr["cross"].reset_index(names="candidate"), races=rr["races"])
            winner = rr["standings"]["candidate"].iloc[0]
            last = rr["last_race"]
            plot_paths += [plots.cross_table(rr["cross"], out_dir / "cross_table.png"),
                           plots.gap_to_leader(last.gap_s, [f"{r.entry}@{r.grid}" for r in last.cars.itertuples()], out_dir / "gap_to_leader.png"),
                           plots.passes_by_section(rr["passes"], out_dir / "passes_by_section.png")]
            from sophy.reports.race_video import race_gif, save_replay

            labels = [f"{r.entry}@{r.grid}" for r in last.cars.itertuples()]
            save_replay(out_dir / "final_race.npz", last.trace, labels, track.name)
            plot_paths.append(race_gif(track, last.trace, list(last.cars["entry"]), out_dir / "final_race.gif", every=10))
            sink({f"round_robin.points.{_safe(n)}": float(p) for n, p in zip(rr["standings"]["candidate"], rr["standings"]["points"])}, 0)
        for name, table in tables.items():
            table.to_csv(out_dir / f"{name}.csv", index=False)
            (out_dir / f"{name}.html").write_text(table.to_html(index=False, float_format=lambda v: f"{v:.3f}"))
            sink.log_artifact(out_dir / f"{name}.csv", "tables")
            sink.log_artifact(out_dir / f"{name}.html", "tables")
        for p in plot_paths:
            sink.log_artifact(p, "plots")
        sink.log_params({"track": track.name, "car": car.name, "candidates": str(len(cands)),
                         "round_robin": str(scfg.round_robin), "winner": winner})
        versions = {}
        if scfg.register:
            versions = _register(cl, run_id, scfg.model_name or f"sophy-{track.name}", cands, winner, sink)
        (out_dir / "selection.json").write_text(json.dumps({"winner": winner, "chosen": chosen, "run_id": run_id,
                                                            "model_versions": versions}, indent=1))
        sink.flush()
        status = "FINISHED"
    finally:
        sink.flush()
        cl.set_terminated(run_id, status)
    print(ranked[["rank", "candidate", "overall", "best_lap_s", "off_course_s", "collisions"]].to_string(index=False))
    if "standings" in tables:
        print(tables["standings"].to_string(index=False))
    print(f"champion: {winner}")
    if versions:
        model = scfg.model_name or f"sophy-{track.name}"
        print(f"  registered as models:/{model}@champion (version {versions[winner]})")
    print(f"  tables and plots: {out_dir}")
    print(f"  MLflow run: {run_id} ({uri})")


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


def _register(cl, run_id: str, model: str, cands, winner: str, sink) -> dict[str, str]:
    """A model version per candidate (its checkpoint logged under candidates/), alias champion."""
    try:
        cl.get_registered_model(model)
    except Exception:
        cl.create_registered_model(model, description="sophy policies chosen by sophy select")
    run = cl.get_run(run_id)
    versions = {}
    for c in cands:
        sub = f"candidates/{_safe(c.name)}"
        sink.log_artifact(c.path, sub)
        mv = cl.create_model_version(model, source=f"{run.info.artifact_uri}/{sub}", run_id=run_id,
                                     tags={"candidate": c.name, "checkpoint": str(c.path)})
        versions[c.name] = mv.version
    cl.set_registered_model_alias(model, "champion", versions[winner])
    return versions


def run(argv: list[str]) -> int:
    from sophy.cli.hydra_entry import expand_track_path, overrides_of, passthrough, run_hydra

    argv = expand_track_path([FRIENDLY.get(a, a) for a in argv])
    if not passthrough(argv):
        validate(overrides_of(argv))
    return run_hydra("select", "sophy select", argv, run_job)
