"""sophy select end to end on tiny checkpoints, the n-athlon's determinism, bad checkpoints."""

import json
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from sophy.env.features import FeatureConfig
from sophy.env.rewards import load_reward
from sophy.selection.candidates import discover, load_candidates
from sophy.selection.config import SelectConfig, SkillTest
from sophy.selection.stages import Arena, nathlon_stage
from sophy.sim.car import get_car

FEATURES = {"n_course_points": 20, "max_nearby": 2}


def test_nathlon_is_deterministic_under_a_seed(tmp_path, tracks, tiny_run):
    run = tiny_run(tmp_path / "run", 2)
    cands = load_candidates(discover([str(run)], "oval", 4, None))
    arena = Arena(tracks["oval"], get_car("gt3"), load_reward("maggiore"), FeatureConfig(**FEATURES))
    cfg = SelectConfig(nathlon=[SkillTest("tt", "time_trial"), SkillTest("defend", "defend"), SkillTest("pass", "slipstream_pass")],
                       nathlon_seeds=[3])
    a = nathlon_stage(arena, cands, cfg)
    b = nathlon_stage(arena, cands, cfg)
    pd.testing.assert_frame_equal(a, b)
    assert list(a["rank"]) == sorted(a["rank"]) and set(a.columns) >= {"tt", "defend", "pass", "overall", "rank"}


def test_corrupt_and_missing_checkpoints_are_skipped_with_one_line(tmp_path, tiny_run):
    run = tiny_run(tmp_path / "run", 1)
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"garbage")
    msgs = []
    cands = load_candidates(discover([str(run), str(bad), str(tmp_path / "missing.pt")], "oval", 4, None), msgs.append)
    assert len(cands) == 1
    assert len(msgs) == 2 and all("\n" not in m for m in msgs)
    assert "corrupt" in msgs[0] and "no such checkpoint" in msgs[1]


def sophy(args, runs, timeout=600):
    env = {**os.environ, "SOPHY_RUNS_DIR": str(runs)}
    return subprocess.run([sys.executable, "-m", "sophy.cli.main", *args], capture_output=True, text=True, env=env, timeout=timeout)


QUICK = ["select.filter.seeds=[0]", "select.nathlon_seeds=[0]", "select.races_per_pair=2", "select.top_k=3",
         "select.nathlon=[{name: tt, kind: time_trial}, {name: grid, kind: grid_start}]"]


@pytest.mark.parametrize("flag", ["--round-robin", pytest.param("select.round_robin=true select.parallel=true", marks=pytest.mark.ray)])
def test_select_end_to_end_on_three_tiny_checkpoints(tmp_path, flag, tiny_run):
    run = tiny_run(tmp_path / "run", 3)
    (tmp_path / "run" / "checkpoints" / "epoch_0004").mkdir()
    (tmp_path / "run" / "checkpoints" / "epoch_0004" / "checkpoint.pt").write_bytes(b"truncated")
    runs = tmp_path / "runs"
    proc = sophy(["select", *flag.split(), "experiment=smoke", f"select.sources=[{run}]", "select.max_per_run=4", *QUICK], runs)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "skipped:" in proc.stderr and "epoch_0004" in proc.stderr
    out_dir = next((runs / "select").iterdir())
    ranked = pd.read_csv(out_dir / "nathlon.csv")
    assert list(ranked["rank"]) == sorted(ranked["rank"]) and {"tt", "grid", "overall"} <= set(ranked.columns)
    standings = pd.read_csv(out_dir / "standings.csv")
    assert len(standings) == 3 and list(standings["place"]) == [1, 2, 3]
    races = pd.read_csv(out_dir / "races.csv")
    assert len(races) == 3 * 2  # 3 pairs x 2 races
    # 4 v 4 with 10-8-6-5-4-3-2-1: 39 points per race in all
    assert standings["points"].sum() == 39 * len(races)
    for name in ("pareto.png", "nathlon.png", "cross_table.png", "gap_to_leader.png", "passes_by_section.png", "filter.html"):
        assert (out_dir / name).is_file(), name
    assert {"penalties", "penalty_s", "warnings", "at_fault_collisions"} <= set(standings.columns)
    sel = json.loads((out_dir / "selection.json").read_text())
    assert sel["winner"] == standings["candidate"].iloc[0]
    # Random-init policies drive no clean lap, and the report says the rule could not apply.
    assert not pd.read_csv(out_dir / "filter.csv")["clean_lap"].any()
    assert "no candidate drove a clean lap" in proc.stdout
    import mlflow
    from mlflow.tracking import MlflowClient

    uri = f"sqlite:///{runs / 'mlflow.db'}"
    client = MlflowClient(uri)
    run_info = client.get_run(sel["run_id"])
    assert run_info.info.status == "FINISHED" and run_info.data.tags["sophy.kind"] == "select"
    metrics = run_info.data.metrics
    for name in standings["candidate"]:
        safe = name.replace("/", "_")
        assert metrics[f"round_robin.penalties.{safe}"] == standings.set_index("candidate").loc[name, "penalties"]
        assert f"filter.warnings.{safe}" in metrics
    champion = client.get_model_version_by_alias("sophy-oval", "champion")
    assert champion.tags["candidate"] == sel["winner"]
    mlflow.set_tracking_uri(uri)
    from sophy.agent.policy import Policy

    path = mlflow.artifacts.download_artifacts("models:/sophy-oval@champion")
    obs = np.zeros((1, Policy.from_checkpoint(path).obs_dim), np.float32)
    assert Policy.from_checkpoint(path).act(obs, explore=False).shape == (1, 2)


def test_select_without_any_checkpoint_exits_2(tmp_path):
    proc = sophy(["select", "experiment=smoke", f"select.sources=[{tmp_path / 'nothing.pt'}]"], tmp_path / "runs")
    assert proc.returncode == 2 and "no loadable candidate" in proc.stderr
    # a failed select leaves neither a store nor a select folder
    assert not (tmp_path / "runs" / "mlflow.db").exists() and not list((tmp_path / "runs").glob("select/*"))
    proc = sophy(["select", "experiment=smoke"], tmp_path / "runs")
    assert proc.returncode == 2 and "no MLflow store" in proc.stderr and proc.stderr.strip().count("\n") == 0
    assert not (tmp_path / "runs" / "mlflow.db").exists() and not list((tmp_path / "runs").glob("select/*"))


@pytest.mark.parametrize("override", ["select.top_kk=3", "select.stewards.heavy_mps=-1"])
def test_select_bad_override_exits_2_without_a_run(tmp_path, override):
    proc = sophy(["select", override], tmp_path)
    assert proc.returncode == 2 and proc.stderr.strip().count("\n") == 0
    assert not (tmp_path / "mlflow.db").exists() and not (tmp_path / "select").exists()
