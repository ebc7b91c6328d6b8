"""``hydra/launcher=sophy_ray``: a two-job sweep on a local 2-CPU Ray cluster runs both jobs at
once, loses no run, and nests both FINISHED MLflow runs under the sweep's parent run."""

import json
import os
import subprocess
import sys


def test_two_smoke_jobs_run_side_by_side_as_nested_finished_runs(tmp_path):
    env = {**os.environ, "SOPHY_RUNS_DIR": str(tmp_path)}
    proc = subprocess.run([sys.executable, "-m", "sophy.cli.main", "train", "-m", "hydra/launcher=sophy_ray",
                           "experiment=smoke", "seed=0,1", "cluster.num_cpus=2"],
                          capture_output=True, text=True, env=env, timeout=420)
    assert proc.returncode == 0, proc.stderr[-3000:]
    (sweep,) = (tmp_path / "multirun").iterdir()
    jobs = [json.loads(line) for line in (sweep / "launcher.jsonl").read_text().splitlines()]
    assert [j["job"] for j in jobs] == [0, 1] and all(j["status"] == "COMPLETED" for j in jobs), jobs
    a, b = jobs
    assert a["start"] < b["end"] and b["start"] < a["end"], jobs  # the two jobs overlapped in time
    # No run lost: each job's folder names its MLflow run, and both are nested FINISHED runs.
    from mlflow.tracking import MlflowClient

    client = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    exp = client.get_experiment_by_name("oval")
    runs = {r.info.run_id: r for r in client.search_runs([exp.experiment_id])}
    child_ids = [json.loads((sweep / str(k) / "run.json").read_text())["mlflow_run_id"] for k in (0, 1)]
    parents = {runs[c].data.tags.get("mlflow.parentRunId") for c in child_ids}
    assert len(parents) == 1 and None not in parents, parents
    (parent,) = parents
    assert runs[parent].info.run_name.startswith("sweep-") and runs[parent].info.status == "FINISHED"
    assert [runs[c].info.status for c in child_ids] == ["FINISHED", "FINISHED"]
    assert len(runs) == 3, [r.info.run_name for r in runs.values()]  # one parent, two children, no strays
