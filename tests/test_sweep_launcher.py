"""``hydra/launcher=sophy_ray``: sweep jobs run side by side on a local Ray cluster, lose no run,
and nest their FINISHED MLflow runs under the sweep's parent run."""

import json
import os
import subprocess
import sys
from types import SimpleNamespace

import pytest


@pytest.mark.ray
def test_the_sweep_engine_runs_two_one_cpu_jobs_at_once_on_two_cpus(tmp_path):
    """A barrier, not a clock: each job waits until both have started. Jobs run one after the
    other would leave the first waiting alone until its guard ran out, and it would return 1."""
    import ray

    from sophy.orchestration.sweep import run_jobs

    barrier = tmp_path / "barrier"
    barrier.mkdir()

    def job(name: str) -> int:
        import time

        (barrier / name).touch()
        guard = time.monotonic() + 300.0  # only a hung cluster gets here; a slow one does not
        while len(list(barrier.iterdir())) < 2 and time.monotonic() < guard:
            time.sleep(0.05)
        return len(list(barrier.iterdir()))

    try:
        out = run_jobs(job, ["a", "b"], [1.0, 1.0], {}, SimpleNamespace(address=None, num_cpus=2))
    finally:
        ray.shutdown()
    assert [result for result, _, _ in out] == [2, 2], out
    assert all(start <= end for _, start, end in out)


@pytest.mark.ray
def test_two_smoke_jobs_run_as_nested_finished_runs_under_one_parent(tmp_path):
    env = {**os.environ, "SOPHY_RUNS_DIR": str(tmp_path)}
    proc = subprocess.run([sys.executable, "-m", "sophy.cli.main", "train", "-m", "hydra/launcher=sophy_ray",
                           "experiment=smoke", "seed=0,1", "cluster.num_cpus=2"],
                          capture_output=True, text=True, env=env, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    (sweep,) = (tmp_path / "multirun").iterdir()
    jobs = [json.loads(line) for line in (sweep / "launcher.jsonl").read_text().splitlines()]
    assert [j["job"] for j in jobs] == [0, 1] and all(j["status"] == "COMPLETED" for j in jobs), jobs
    assert all(j["start"] <= j["end"] for j in jobs), jobs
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
