"""sophy train: config composition, bad input, in-process and Ray smoke runs, resume, multirun."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from sophy.cli.schema import build_run_spec
from sophy.core.errors import SophyInputError
from sophy.core.paths import CONF_DIR, SHIPPED_CIRCUITS_DIR

GROUPS = ["track", "car", "reward", "scenarios", "algo", "replay", "trainer", "opponents", "cluster", "mlflow", "env", "experiment"]
SMOKE = ["experiment=smoke", "cluster.runner=inprocess"]


def options(group):
    return sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))


def composed(overrides):
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        return OmegaConf.to_container(compose("train", overrides=overrides), resolve=True)


def ring_csv(path):
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    path.write_text("\n".join(f"{400 * np.cos(a):.2f},{250 * np.sin(a):.2f},6,6" for a in t))
    return path


def test_the_learner_takes_turns_with_the_rollout_where_its_matmuls_are_fp32_and_its_threads_follow():
    def spec_of(*overrides):
        spec, _ = build_run_spec(composed(list(overrides)), Path("/dev/null"))
        return spec.cluster.colocate, spec.algo.threads

    # auto, on the local 2-CPU cluster: turns (both CPUs for the update) in fp32, actors in bf16
    assert spec_of("algo.precision=fp32") == (True, 2)
    assert spec_of("algo.precision=bf16") == (False, 1)  # the learner on its own CPU
    assert spec_of("algo.precision=fp32", "cluster.colocate=false") == (False, 1)
    assert spec_of("algo.precision=bf16", "cluster.colocate=true") == (True, 2)
    assert spec_of("algo.precision=fp32", "cluster.num_cpus=4", "cluster.rollout_workers=3")[0] is False
    assert spec_of("cluster.runner=inprocess", "algo.precision=bf16") == (False, 2)  # in turns, every CPU
    assert spec_of("algo.threads=3")[1] == 3  # set by hand: kept


@pytest.mark.parametrize("group", GROUPS)
def test_every_config_group_option_composes_and_builds(group, tmp_path):
    assert options(group), group
    for option in options(group):
        # a section-based mix needs its own track (a mix naming another track's sections is an error)
        track = [f"track={option}"] if group == "scenarios" and option in options("track") else []
        if group == "track" and option == "csv":  # the template takes the file it is given
            track = [f"track.geometry.csv={ring_csv(tmp_path / 'ring.csv')}"]
        cfg = composed([*track, f"{group}={option}"])
        spec, _ = build_run_spec(cfg, Path("/dev/null"))
        assert spec.track.name == cfg["track"]["name"]


def test_track_picks_car_reward_and_scenarios_and_each_can_be_overridden():
    cfg = composed(["track=sarthe"])
    assert (cfg["car"]["name"], cfg["reward"]["name"], cfg["scenarios"]["name"]) == ("x2019", "sarthe", "sarthe")
    cfg = composed(["track=sarthe", "reward=maggiore", "car=gt3"])
    assert (cfg["car"]["name"], cfg["reward"]["name"], cfg["scenarios"]["name"]) == ("gt3", "maggiore", "sarthe")
    assert composed(["experiment=time_trial"])["scenarios"]["name"] == "time_trial"
    assert composed(["reward.weights.collision=8"])["reward"]["weights"]["collision"] == 8


def test_a_mix_with_another_tracks_sections_is_an_input_error():
    with pytest.raises(SophyInputError, match="no section 'mulsanne_1'"):
        build_run_spec(composed(["scenarios=sarthe"]), Path("/dev/null"))


def test_typos_and_bad_values_are_input_errors():
    cfg = composed([])
    cfg["trainer"]["epoch_lenght"] = 5
    with pytest.raises(SophyInputError, match="epoch_lenght"):
        build_run_spec(cfg, Path("/dev/null"))
    cfg = composed(["algo.gamma=2"])
    with pytest.raises(SophyInputError, match="gamma"):
        build_run_spec(cfg, Path("/dev/null"))


def sophy(args, runs, timeout=300):
    env = {**os.environ, "SOPHY_RUNS_DIR": str(runs)}
    return subprocess.run([sys.executable, "-m", "sophy.cli.main", *args], capture_output=True, text=True, env=env, timeout=timeout)


def mlflow_runs(runs, experiment="oval"):
    from mlflow.tracking import MlflowClient

    client = MlflowClient(f"sqlite:///{runs / 'mlflow.db'}")
    exp = client.get_experiment_by_name(experiment)
    return client, ([] if exp is None else client.search_runs([exp.experiment_id]))


@pytest.mark.parametrize("args, message", [
    (["algo.gama=3"], "algo.gama"),
    (["track=nowhere"], "track/nowhere"),
    (["algo.gamma=2"], "gamma"),
    (["+trainer.epoch_lenght=3"], "epoch_lenght"),
    (["-m", "reward.weights.collision=2,oops"], "collision"),
    (["resume=/no/such/run"], "resume"),
    (["algo.critic_lr=1e6"], "learning rates must be in (0, 1]"),
    (["cluster.num_cpus=0"], "cluster.num_cpus must be > 0"),
    (["cluster.rollout_niceness=25"], "cluster.rollout_niceness must be in 0..19"),
    (["cluster.colocate=maybe"], "cluster.colocate must be true, false or auto"),
    (["-m", "hydra/launcher=sophy_ray", "cluster.job_cpus=0,1"], "cluster.job_cpus must be > 0"),
    (["-m", "hydra/launcher=sophy_rayy", "seed=0,1"], "sophy_rayy"),
    (["cluster.rollout_workers=3"], "need 4 CPUs"),
    (["trainer.init_from=/no/such/checkpoint"], "no such checkpoint"),
    (["trainer.eval_worlds=4"], "exceeds cluster.worlds_per_worker=3"),
    (["trainer.demo_floor=1.5"], "trainer.demo_floor must be in [0, 1)"),
    (["algo.bc_weight=-1"], "bc_weight must be >= 0"),
    (["algo.precision=fp16"], "precision must be auto, fp32 or bf16"),
    (["algo.teacher_weight=-1"], "teacher_weight must be >= 0"),
    (["algo.teacher_floor=2"], "teacher_floor must be in [0, 1]"),
    (["trainer.teacher_pace=2"], "trainer.teacher_pace must be within [0.1, 1.05]"),
    (["trainer.teacher_clear_m=-5"], "trainer.teacher_clear_m must be >= 0"),
    (["track=sepang"], "sophy tracks fetch sepang"),  # a circuit of the TUM database not fetched yet
])
def test_bad_overrides_exit_2_with_one_line_and_no_run(tmp_path, monkeypatch, capfd, args, message):
    """In this process, through the same ``main`` the ``sophy`` script calls (tests/test_cli.py
    runs such cases as subprocesses): each fails in validation, before any run starts."""
    from sophy.cli.main import main

    monkeypatch.setenv("SOPHY_RUNS_DIR", str(tmp_path))
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    monkeypatch.delenv("SOPHY_CIRCUITS_DIR", raising=False)
    code = main(["train", *args])
    err = capfd.readouterr().err
    assert code == 2, err
    assert err.strip().count("\n") == 0 and message in err
    assert not (tmp_path / "mlflow.db").exists() and not (tmp_path / "train").exists()


def only_run_dir(runs):
    dirs = list((runs / "train").iterdir())
    assert len(dirs) == 1
    return dirs[0]


def test_smoke_training_in_process_then_resume(tmp_path):
    proc = sophy(["train", *SMOKE, "trainer.max_epochs=3"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "MLflow run:" in proc.stdout
    # not a terminal: one plain progress line an epoch, with the updates and their rate
    lines = [line for line in proc.stderr.splitlines() if line.startswith("sophy train: epoch ")]
    assert [line.split(" | ")[0] for line in lines] == [f"sophy train: epoch {k}" for k in (1, 2, 3)], proc.stderr[-2000:]
    assert all("updates/s" in line and "best clean lap" in line for line in lines)
    assert "updates 450 |" in lines[-1]
    run_dir = only_run_dir(tmp_path)
    ckpt = run_dir / "checkpoints" / "latest" / "checkpoint.pt"
    assert ckpt.is_file() and (run_dir / "checkpoints" / "epoch_0003" / "checkpoint.pt").is_file()
    import torch

    first = torch.load(ckpt, weights_only=False)
    assert first["extra"]["epoch"] == 3 and first["counters"]["updates"] >= 3 * 150
    client, runs = mlflow_runs(tmp_path)
    assert len(runs) == 1 and runs[0].info.status == "FINISHED"
    metrics = runs[0].data.metrics
    for key in ("train.loss_critic", "train.critic_grad_norm", "train.q_mean", "rollout.car_steps_per_s", "reward.progress", "eval.off_course_s"):
        assert key in metrics, key
    artifacts = {a.path for a in client.list_artifacts(runs[0].info.run_id)}
    assert {"config.yaml", "plots", "checkpoints", "summary.json"} <= artifacts
    # resume from the run folder: the counters continue and the same MLflow run goes on
    proc = sophy(["train", f"resume={run_dir}", "trainer.max_epochs=4"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    second = torch.load(ckpt, weights_only=False)
    assert second["extra"]["epoch"] == 4 and second["counters"]["updates"] > first["counters"]["updates"]
    assert second["extra"]["car_steps"] > first["extra"]["car_steps"]
    _, runs = mlflow_runs(tmp_path)
    assert len(runs) == 1
    assert json.loads((run_dir / "run.json").read_text())["mlflow_run_id"] == runs[0].info.run_id


def latest_epoch(runs: Path) -> int:
    """The epoch that ``checkpoints/latest`` holds now (0 while there is none): the state a
    resume would start from. ``latest`` is replaced by an atomic rename, so any read is whole."""
    found = list(runs.glob("train/*/checkpoints/latest/checkpoint.pt"))
    if not found:
        return 0
    try:
        return int(torch.load(found[0], weights_only=False)["extra"]["epoch"])
    except FileNotFoundError:  # replaced between the glob and the read
        return 0


def wait_for_latest_epoch(proc: subprocess.Popen, runs: Path, epoch: int, limit_s: float = 540.0) -> int:
    """Poll until ``latest`` holds ``epoch`` or more, or the run ends; the limit is only a guard
    against a hung run (a slow host takes longer, the test does not then fail)."""
    import time

    deadline = time.monotonic() + limit_s
    seen_mtime = None
    while time.monotonic() < deadline and proc.poll() is None:
        found = list(runs.glob("train/*/checkpoints/latest/checkpoint.pt"))
        mtime = found[0].stat().st_mtime_ns if found else None
        if mtime is not None and mtime != seen_mtime:
            seen_mtime = mtime
            if latest_epoch(runs) >= epoch:
                return latest_epoch(runs)
        time.sleep(0.1)
    return latest_epoch(runs)


def test_a_run_killed_with_sigkill_resumes_from_its_folder_alone(tmp_path):
    import signal

    env = {**os.environ, "SOPHY_RUNS_DIR": str(tmp_path)}
    proc = subprocess.Popen([sys.executable, "-m", "sophy.cli.main", "train", *SMOKE, "trainer.max_epochs=8",
                             "trainer.max_minutes=30"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        reached = wait_for_latest_epoch(proc, tmp_path, 3)
        assert proc.poll() is None, f"the run ended (rc {proc.returncode}) before it could be killed"
        assert reached >= 3
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait(60)
    run_dir = only_run_dir(tmp_path)
    config, meta = (run_dir / "config.yaml").read_bytes(), (run_dir / "run.json").read_bytes()
    killed_at = torch.load(run_dir / "checkpoints" / "latest" / "checkpoint.pt", weights_only=False)
    epoch = killed_at["extra"]["epoch"]
    assert 3 <= epoch < 8
    # a resume may change only time limits and the cluster size
    bad = sophy(["train", f"resume={run_dir}", "algo.critic_lr=0.001"], tmp_path)
    assert bad.returncode == 2 and "would change the run" in bad.stderr and bad.stderr.strip().count("\n") == 0
    done = sophy(["train", f"resume={run_dir}"], tmp_path)  # the folder alone
    assert done.returncode == 0, done.stderr[-2000:]
    final = torch.load(run_dir / "checkpoints" / "latest" / "checkpoint.pt", weights_only=False)
    # the counters go on from the last epoch checkpoint: at most the epoch in progress is lost,
    # and the run ends where the uninterrupted one would have: epoch 8, 8 x 150 updates
    assert final["extra"]["epoch"] == 8
    assert final["counters"]["updates"] == 8 * 150 and final["extra"]["car_steps"] > killed_at["extra"]["car_steps"]
    assert (run_dir / "checkpoints" / f"epoch_{epoch + 1:04d}").is_dir()
    assert (run_dir / "config.yaml").read_bytes() == config and (run_dir / "run.json").read_bytes() == meta
    assert len((run_dir / "resumes.jsonl").read_text().splitlines()) == 1
    assert [p.name for p in (tmp_path / "train").iterdir()] == [run_dir.name]  # no stray folder
    _, runs = mlflow_runs(tmp_path)
    assert len(runs) == 1 and runs[0].info.status == "FINISHED"


def test_resume_falls_back_from_a_truncated_latest_with_one_warning(tmp_path):
    assert sophy(["train", *SMOKE, "trainer.max_epochs=3"], tmp_path).returncode == 0
    run_dir = only_run_dir(tmp_path)
    latest = run_dir / "checkpoints" / "latest" / "checkpoint.pt"
    latest.write_bytes(latest.read_bytes()[: latest.stat().st_size // 2])
    proc = sophy(["train", f"resume={run_dir}", "trainer.max_epochs=4"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    warnings = [line for line in proc.stderr.splitlines() if "warning:" in line]
    assert len(warnings) == 1 and "corrupt checkpoint" in warnings[0] and "resuming from epoch_0003" in warnings[0]
    assert torch.load(latest, weights_only=False)["extra"]["epoch"] == 4
    _, runs = mlflow_runs(tmp_path)
    assert runs[0].info.status == "FINISHED"


def test_divergence_stops_the_run_with_one_line_and_marks_it_failed(tmp_path):
    proc = sophy(["train", *SMOKE, "trainer.max_epochs=3", "reward.weights.progress=1e39"], tmp_path)
    assert proc.returncode == 1, proc.stderr[-2000:]
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("error: training diverged: reward entering replay table") and "last good checkpoint" in last
    client, runs = mlflow_runs(tmp_path)
    assert len(runs) == 1 and runs[0].info.status == "FAILED"
    assert runs[0].data.tags["sophy.failure"].startswith("training diverged: reward")
    assert runs[0].data.metrics["train.diverged"] == 1.0
    assert not (only_run_dir(tmp_path) / "checkpoints" / "latest").exists()  # nothing written after it


def test_a_learner_update_that_explodes_raises_before_any_optimiser_step():
    from sophy.agent.config import QRSACConfig
    from sophy.agent.qr_sac import QRSACLearner
    from sophy.core.batch import TransitionBatch
    from sophy.core.errors import DivergenceError

    learner = QRSACLearner(4, 2, QRSACConfig(hidden=[8], n_quantiles=4, batch_size=4, divergence_bound=10.0))
    rng = np.random.default_rng(0)
    batch = TransitionBatch(rng.normal(size=(4, 4)).astype(np.float32), rng.uniform(-1, 1, (4, 2)).astype(np.float32),
                            np.full((4, 1), 1e4, np.float32), rng.normal(size=(4, 4)).astype(np.float32),
                            np.zeros((4, 1), np.float32), np.full((4, 1), 0.9, np.float32))
    before = [p.detach().clone() for p in learner.critics.parameters()]
    with pytest.raises(DivergenceError, match="at update 1"):
        learner.update(batch)
    assert all(torch.equal(a, b) for a, b in zip(before, learner.critics.parameters()))
    assert learner.updates == 0


def test_the_sink_counts_what_it_cannot_store():
    from sophy.reports.run_store import MlflowSink

    class Client:
        def __init__(self):
            self.metrics = []

        def log_batch(self, run_id, metrics=()):
            self.metrics.extend(metrics)

    sink = MlflowSink(Client(), "run", flush_every=1)
    sink({"train.loss_critic": float("inf"), "train.q_mean": 1.0, "eval.best_lap_s": float("nan")}, 5)
    got = {m.key: m.value for m in sink.client.metrics}
    assert got == {"train.q_mean": 1.0, "sink.nonfinite_dropped": 1.0}  # no lap yet is not a drop
    assert sink.dropped == {"train.loss_critic": 1}


def test_multirun_gives_nested_runs_under_one_parent_and_compare_reads_them(tmp_path, monkeypatch, capfd):
    proc = sophy(["train", "-m", *SMOKE, "trainer.max_epochs=3", "reward.weights.collision=2,4"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    client, runs = mlflow_runs(tmp_path)
    children = [r for r in runs if "mlflow.parentRunId" in r.data.tags]
    parents = {r.info.run_id for r in runs} - {r.info.run_id for r in children}
    assert len(children) == 2 and len(parents) == 1
    assert {r.data.tags["mlflow.parentRunId"] for r in children} == parents
    assert sorted(r.data.params["reward.weights.collision"] for r in children) == ["2", "4"]
    # sophy compare <parent>: the differing param against the eval figures, logged to the parent
    parent = parents.pop()
    proc = sophy(["compare", parent, "--at", "1,2"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    header = proc.stdout.splitlines()[0].split()
    for column in ("reward.weights.collision", "first_clean_lap_min", "ratio_at_1", "ratio_at_2", "consistency", "updates_per_s"):
        assert column in header, (column, header)
    assert "seed" not in header  # only the params that differ
    table = next((tmp_path / "compare").iterdir()) / "compare.csv"
    import pandas as pd

    frame = pd.read_csv(table)
    assert sorted(frame["reward.weights.collision"]) == [2, 4] and (frame["evals"] >= 1).all()
    assert (frame["updates_per_s"] > 0).all()
    logged = {a.path for a in client.list_artifacts(parent, "compare")}
    assert {"compare/compare.csv", "compare/compare.png", "compare/compare.md"} <= logged
    # the README's form, `sophy compare runs/multirun/<stamp>`: the sweep's folder, as a relative path
    folder = next((tmp_path / "multirun").iterdir())
    proc = sophy(["compare", os.path.relpath(folder), "--at", "1,2"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.splitlines()[0].split() == header and f"logged to the parent run {parent}" in proc.stdout
    proc = sophy(["compare", str(tmp_path)], tmp_path)  # a folder no sweep ran in
    assert proc.returncode == 2 and proc.stderr.strip().count("\n") == 0 and "no one sweep" in proc.stderr, proc.stderr
    # the same two runs given by id; a bad id is a one-line error with exit code 2 (in this
    # process, through the script's own main)
    from sophy.cli.main import main

    monkeypatch.setenv("SOPHY_RUNS_DIR", str(tmp_path))
    ids = [c.info.run_id for c in children]
    assert main(["compare", *ids]) == 0
    capfd.readouterr()
    for bad in (["0" * 32], [ids[0]], [ids[0], "nosuchrun"], [parent, "--at", "x"]):
        code, err = main(["compare", *bad]), capfd.readouterr().err
        assert code == 2 and err.strip().count("\n") == 0 and "error:" in err, (bad, err)


@pytest.mark.ray
def test_a_rollout_actor_killed_mid_run_is_restarted_and_the_run_goes_on(tmp_path, monkeypatch, capfd):
    """The driver's own progress callback kills worker 1 after the first epoch and, from the third,
    asks the restarted actor for its process id until it answers: states, not sleeps."""
    import ray

    from sophy.orchestration.ray_runner import RayRun, start_ray
    from sophy.orchestration.run_session import RunSession

    monkeypatch.setenv("SOPHY_RUNS_DIR", str(tmp_path))
    cfg = composed(["experiment=smoke", "trainer.max_epochs=5", "cluster.rollout_workers=2", "cluster.cpus_per_worker=0.5",
                    "cluster.colocate=false"])  # rollout actors beside the learner
    spec, _ = build_run_spec(cfg, tmp_path / "run")
    start_ray(spec.cluster)
    try:
        pids = {}

        def progress(state):
            if "killed" not in pids and state["epoch"] >= 1:
                pids["killed"] = ray.get(run.workers[1].pid.remote())
                ray.kill(run.workers[1], no_restart=False)
            elif "killed" in pids and "restarted" not in pids and state["epoch"] >= 3:
                pids["restarted"] = answer(run.workers[1].pid)
                pids["niceness"] = answer(run.workers[1].niceness)  # re-applied by the restart

        def answer(method, guard_s=300.0):
            """The actor's answer once it is back: a call while it restarts fails at once
            (ActorUnavailableError), so ask again until it answers (the guard is for a hung one)."""
            import time

            deadline = time.monotonic() + guard_s
            while True:
                try:
                    return ray.get(method.remote(), timeout=guard_s)
                except ray.exceptions.ActorUnavailableError:
                    if time.monotonic() > deadline:
                        raise
                    time.sleep(0.1)

        run = RayRun(RunSession(spec, progress=progress, build_trainer=False))
        result = run.run()
    finally:
        ray.shutdown()
    assert result.epochs == 5 and result.stopped_by == "max_epochs"
    assert pids["restarted"] != pids["killed"], pids  # a new process answers for worker 1
    assert pids["niceness"] == spec.cluster.rollout_niceness == 10, pids
    err = capfd.readouterr().err
    assert "constructor arguments in the object store" not in err, err[-3000:]


def test_ctrl_c_stops_cleanly_with_a_final_checkpoint(tmp_path):
    import signal

    env = {**os.environ, "SOPHY_RUNS_DIR": str(tmp_path)}
    # output to files, not pipes: a pipe nobody reads until the end could fill and stall the run
    with open(tmp_path / "stdout.txt", "w") as stdout, open(tmp_path / "stderr.txt", "w") as stderr:
        proc = subprocess.Popen([sys.executable, "-m", "sophy.cli.main", "train", *SMOKE, "trainer.max_epochs=100000",
                                 "trainer.max_minutes=30"], stdout=stdout, stderr=stderr, env=env)
        try:
            assert wait_for_latest_epoch(proc, tmp_path, 2) >= 2 and proc.poll() is None, proc.returncode
            proc.send_signal(signal.SIGINT)
            proc.wait(300)
        finally:
            proc.kill()
    out, err = (tmp_path / "stdout.txt").read_text(), (tmp_path / "stderr.txt").read_text()
    assert proc.returncode == 0, err[-2000:]
    assert "stopped by interrupted" in out
    _, runs = mlflow_runs(tmp_path)
    assert runs[0].info.status == "KILLED"
    run_dir = only_run_dir(tmp_path)
    latest = torch.load(run_dir / "checkpoints" / "latest" / "checkpoint.pt", weights_only=False)
    assert latest["extra"]["epoch"] >= 2


@pytest.mark.ray
def test_ray_smoke_ignores_a_stale_cluster_file_and_a_named_dead_cluster_exits_2(tmp_path):
    import shutil
    import tempfile

    ray_tmp = Path(tempfile.mkdtemp(prefix="rt", dir="/tmp"))  # short: Ray's socket paths
    try:
        (ray_tmp / "ray").mkdir()
        (ray_tmp / "ray" / "ray_current_cluster").write_text("127.0.0.1:6999")  # left by a dead cluster
        env = {**os.environ, "SOPHY_RUNS_DIR": str(tmp_path), "RAY_TMPDIR": str(ray_tmp)}
        env.pop("RAY_ADDRESS", None)
        run = lambda *args: subprocess.run([sys.executable, "-m", "sophy.cli.main", "train", *args],  # noqa: E731
                                           capture_output=True, text=True, env=env, timeout=300)
        # the Ray smoke run: a local cluster, despite the stale file; the learner actor runs its
        # rollout worker in turns with its updates (cluster.colocate)
        proc = run("experiment=smoke", "trainer.max_epochs=2", "cluster.colocate=true")
        assert proc.returncode == 0, proc.stderr[-2000:]
        run_dir = only_run_dir(tmp_path)
        assert torch.load(run_dir / "checkpoints" / "latest" / "checkpoint.pt", weights_only=False)["extra"]["epoch"] == 2
        _, runs = mlflow_runs(tmp_path)
        assert runs[0].info.status == "FINISHED" and "train.loss_critic" in runs[0].data.metrics
        assert runs[0].data.metrics["timers.rollout_policy_s"] > 0  # the actor's own worker drove
        assert runs[0].data.params["cluster.colocated"] == "True"
        dead = run("experiment=smoke", "cluster.address=127.0.0.1:6999")
        lines = dead.stderr.strip().splitlines()
        assert dead.returncode == 2 and len(lines) == 1 and "no live Ray cluster" in lines[0], dead.stderr[-2000:]
        assert len(list((tmp_path / "train").iterdir())) == 1  # the dead-cluster try made no run
    finally:
        shutil.rmtree(ray_tmp, ignore_errors=True)


def test_a_csv_track_trains_on_the_generic_mix(tmp_path):
    from sophy.cli.hydra_entry import compose_checked, expand_track_path

    csv = ring_csv(tmp_path / "Ring.csv")
    overrides = expand_track_path([f"track={csv}", "experiment=smoke"])
    assert overrides[:3] == ["track=csv", f"track.geometry.csv={csv}", "track.name=ring"]
    spec, _ = build_run_spec(compose_checked("train", [overrides])[0], Path("/dev/null"))
    assert spec.track.name == "ring" and spec.mix.name == "generic" and 2000 < spec.track.length_m < 2200
    with pytest.raises(SophyInputError, match="not found"):
        expand_track_path([f"track={tmp_path / 'nope.csv'}"])


SUZUKA = SHIPPED_CIRCUITS_DIR / "Suzuka.csv"


def test_a_real_csv_track_races_on_its_own_sections_and_nothing_of_maggiore_leaks():
    from sophy.cli.hydra_entry import compose_checked, expand_track_path, overrides_of

    argv = expand_track_path([f"track={SUZUKA}", "trainer.max_minutes=1"])
    cfg = compose_checked("train", [overrides_of(argv)])[0]
    spec, _ = build_run_spec(cfg, Path("/dev/null"))
    sections = spec.track.section_names()
    picked = {s.name: s.section for s in spec.mix.scenarios if s.section}
    assert set(picked) == {"grid_start", "hairpin_traffic", "chicane_traffic"}
    assert all(name in sections for name in picked.values())
    assert spec.track.sections[spec.track.section_index(picked["grid_start"])].kind == "straight"
    assert spec.track.sections[spec.track.section_index(picked["chicane_traffic"])].kind == "chicane"
    # The composed track is the CSV's alone: no segments, description, length or elevation of another.
    geometry = cfg["track"]["geometry"]
    assert geometry["csv"] == str(SUZUKA) and "segments" not in geometry
    assert not {"description", "stated_length_m", "elevation", "masks"} & set(cfg["track"])
    assert "maggiore" not in str(cfg["track"]).lower().replace("reward': 'maggiore", "")
    assert 5700 < spec.track.length_m < 5900 and spec.track.elevation_range_m() == 0.0


def test_user_track_configs_in_a_folder_of_their_own(tmp_path):
    from sophy.cli.hydra_entry import compose_checked, overrides_of

    (tmp_path / "track").mkdir()
    csv = ring_csv(tmp_path / "Ring.csv")
    (tmp_path / "track" / "myring.yaml").write_text(
        "defaults:\n  - /car@_global_.car: road\n  - /reward@_global_.reward: maggiore\n"
        "  - /scenarios@_global_.scenarios: generic\n  - _self_\n"
        f"name: myring\ncar: road\nreward: maggiore\nscenarios: generic\ngeometry:\n  csv: {csv}\n  kerb_m: 0.5\n"
    )
    for argv in ([f"hydra.searchpath=[file://{tmp_path}]", "track=myring"],
                 ["--config-dir", str(tmp_path), "track=myring"], [f"--config-dir={tmp_path}", "track=myring"]):
        spec, _ = build_run_spec(compose_checked("train", [overrides_of(argv)])[0], Path("/dev/null"))
        assert spec.track.name == "myring" and spec.car.name == "road" and spec.track.kerb_m == 0.5, argv
    with pytest.raises(SophyInputError, match="myring"):
        compose_checked("train", [["track=myring"]])  # without the folder it is not found


def test_an_eval_spanning_two_worlds_is_one_eval_of_both_worlds_cars(tmp_path, monkeypatch):
    """In-process smoke run with two worlds per eval: every eval the run records holds both
    worlds' cars (2 x 8), once, and the parts' figures merge (tests/test_rollout.py checks how)."""
    from sophy.orchestration.inprocess import run_inprocess
    from sophy.orchestration.run_session import RunSession

    monkeypatch.setenv("SOPHY_RUNS_DIR", str(tmp_path))
    # (the first epochs pass inside the warm-up tasks: 6 of 150 updates leave room for evals)
    cfg = composed([*SMOKE, "trainer.max_epochs=6", "trainer.eval_time_limit_s=6", "cluster.worlds_per_worker=2",
                    "trainer.eval_worlds=2"])
    spec, _ = build_run_spec(cfg, tmp_path / "run")
    result = run_inprocess(RunSession(spec))
    assert result.evals, "no eval finished"
    assert all(e["cars"] == 16 for e in result.evals)
    assert all(0.0 <= e["clean_share"] <= 1.0 for e in result.evals)
    assert len({e["epoch"] for e in result.evals}) == len(result.evals)


def test_the_best_clean_policy_is_kept_and_competence_hands_over_from_the_teacher(tmp_path, monkeypatch):
    """Evals reported to a run: only one that drove every car clean with a faster lap replaces
    ``checkpoints/best/`` (a copy of the checkpoint of the weights that drove it), and two fully
    clean evals in a row start the hand-over, once."""
    from sophy.orchestration.run_session import RunSession
    from sophy.rollout.worker import TaskReport
    from sophy.scenarios.tasks import EVAL
    from sophy.selection.candidates import discover

    monkeypatch.setenv("SOPHY_RUNS_DIR", str(tmp_path))
    cfg = composed([*SMOKE, "algo.teacher_weight=2.0", "algo.teacher_handover_evals=2"])
    spec, _ = build_run_spec(cfg, tmp_path / "run")
    session = RunSession(spec)
    learner, per_epoch = session.trainer.learner, spec.trainer.epoch_updates
    for epoch in range(1, 6):  # the checkpoints of epochs 1-5, each a different update count
        session.trainer.epoch, learner.updates = epoch, epoch * per_epoch
        session.write_checkpoint()
    best = tmp_path / "run" / "checkpoints" / "best"

    def report(epoch, clean_share, lap):
        session.handle_reports([TaskReport(EVAL, "eval", epoch, epoch * per_epoch, 100,
                                           {"clean_share": clean_share, "best_lap_s": lap, "cars": 8.0})])

    def kept():
        return json.loads((best / "eval.json").read_text())

    report(1, 0.5, 50.0)  # a fast lap, but not every car clean
    assert not best.exists() and learner.handover_at is None
    report(2, 1.0, 60.0)
    assert kept()["source"] == "epoch_0002" and kept()["best_lap_s"] == 60.0
    assert learner.handover_at is None  # one clean eval is not yet competence
    assert torch.load(best / "checkpoint.pt", weights_only=False)["counters"]["updates"] == 2 * per_epoch
    report(3, 1.0, 61.0)  # clean but slower: the best stays; the second clean eval in a row hands over
    assert kept()["source"] == "epoch_0002" and learner.handover_at == learner.updates
    started = learner.handover_at
    learner.updates += 7
    report(4, 0.9, 40.0)
    report(5, 1.0, 59.0)
    assert kept()["source"] == "epoch_0005" and learner.handover_at == started
    assert session.result("done").best_policy_lap_s == 59.0
    # selection finds the best policy beside the run's last epochs, once
    names = [name for name, _, _ in discover([str(tmp_path / "run")], "x", 2, None)]
    assert names == ["run/epoch_0004", "run/epoch_0005"]
    report(3, 1.0, 58.0)  # epoch 3's weights, older than the two listed
    names = [name for name, _, _ in discover([str(tmp_path / "run")], "x", 2, None)]
    assert names == ["run/best", "run/epoch_0004", "run/epoch_0005"]
