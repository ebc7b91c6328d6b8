"""The demonstration table: decaying batch shares, demo tasks, and the built-in AI's transitions."""

import pytest

from sophy.core.errors import SophyInputError
from sophy.learner.trainer import TrainerConfig
from sophy.scenarios.spec import ScenarioMix
from sophy.scenarios.tasks import DEMO, DEMO_TABLE, EVAL, WARMUP, Task, TaskFactory


def test_demo_share_decays_linearly_and_scenarios_keep_their_proportions():
    cfg = TrainerConfig(demo_share=0.5, demo_decay_updates=1000, epoch_updates=300)
    shares = {"a": 3.0, "b": 1.0}
    start = cfg.batch_shares(shares, 0)
    assert start == pytest.approx({"a": 0.375, "b": 0.125, DEMO_TABLE: 0.5})
    half = cfg.batch_shares(shares, 500)
    assert half[DEMO_TABLE] == pytest.approx(0.25) and half["a"] == pytest.approx(3 * half["b"])
    assert sum(half.values()) == pytest.approx(1.0)
    assert cfg.batch_shares(shares, 5000)[DEMO_TABLE] == 0.0
    assert cfg.demo_epochs() == 4  # ceil(1000 / 300)
    off = TrainerConfig()
    assert not off.demo and off.batch_shares(shares, 0) == shares and off.demo_epochs() == 0


def test_demo_share_decays_to_its_floor_and_stays_there():
    cfg = TrainerConfig(demo_share=0.5, demo_floor=0.1, demo_decay_updates=1000, epoch_updates=300)
    shares = {"a": 3.0, "b": 1.0}
    # hand-worked: 0.1 + 0.4 * (1 - 500 / 1000) = 0.3 at update 500
    assert cfg.batch_shares(shares, 500)[DEMO_TABLE] == pytest.approx(0.3)
    for updates in (1000, 5000, 10**6):
        late = cfg.batch_shares(shares, updates)
        assert late == pytest.approx({"a": 0.675, "b": 0.225, DEMO_TABLE: 0.1})
    assert cfg.demo_epochs() == 4  # demo tasks still stop with the decay; the table stays sampled
    # a floor above the start share holds the start share; without demonstrations it is moot
    high = TrainerConfig(demo_share=0.2, demo_floor=0.3, demo_decay_updates=1000)
    assert high.batch_shares(shares, 0)[DEMO_TABLE] == pytest.approx(0.2) == high.batch_shares(shares, 10**6)[DEMO_TABLE]
    off = TrainerConfig(demo_share=0.0, demo_floor=0.2)
    assert not off.demo and off.batch_shares(shares, 10**6) == shares


@pytest.mark.parametrize("bad", [{"demo_share": 1.0}, {"demo_share": -0.1}, {"demo_task_share": 2.0},
                                 {"demo_decay_updates": 0}, {"demo_pace": [0.9]}, {"demo_pace": [0.05, 0.9]},
                                 {"demo_floor": 1.0}, {"demo_floor": -0.1}])
def test_bad_demo_settings_are_input_errors(bad):
    with pytest.raises(SophyInputError, match="demo"):
        TrainerConfig(**bad)


def test_demo_tasks_only_while_the_demo_phase_lasts_and_never_instead_of_a_due_eval():
    mix = ScenarioMix.from_dict({"name": "tt", "scenarios": [{"name": "time_trial", "share": 1.0}]})
    factory = TaskFactory(mix, eval_every_epochs=1, mistake_share=0.0, demo_task_share=0.5, demo_until_epoch=2, seed=0)
    kinds = [factory.next_task(0, 1, replay_ready=False).kind for _ in range(400)]
    assert set(kinds) == {DEMO, WARMUP} and 0.4 < kinds.count(DEMO) / 400 < 0.6
    factory.on_epoch(1)  # an eval is due: it comes first
    assert factory.next_task(0, 1, replay_ready=True).kind == EVAL
    task = next(t for t in (factory.next_task(0, 1, True) for _ in range(50)) if t.kind == DEMO)
    assert task.scenario == DEMO_TABLE
    factory.on_epoch(2)
    factory.evals_due = 0
    assert DEMO not in {factory.next_task(0, 1, True).kind for _ in range(200)}


def test_demo_worlds_are_driven_by_the_builtin_ai_into_the_demo_table():
    from sophy.agent.config import QRSACConfig
    from sophy.env.config import EnvConfig
    from sophy.env.rewards import RewardConfig
    from sophy.rollout.worker import RolloutWorker
    from sophy.sim.car import get_car
    from sophy.sim.track_io import get_track

    mix = ScenarioMix.from_dict({"name": "tt", "scenarios": [{"name": "time_trial", "share": 1.0}]})
    env = EnvConfig()
    env.features.n_course_points, env.features.max_nearby = 10, 2
    algo = QRSACConfig(hidden=[16, 16], n_step=3)

    def drive(kind):
        worker = RolloutWorker(0, get_track("oval"), get_car("gt3"), RewardConfig(), env, mix, None, algo,
                               n_worlds=1, n_cars=6, stuck_reset_s=0.0, seed=1)
        table = DEMO_TABLE if kind == DEMO else "time_trial"
        chunk = worker.collect(100, lambda wid: Task(kind, table, 7, 1e3))
        return worker, chunk

    worker, chunk = drive(DEMO)
    assert set(chunk.transitions) == {DEMO_TABLE} and len(chunk.transitions[DEMO_TABLE]) > 6 * 90
    assert bool(worker.world.ghost[0])
    demo_m = worker.world.distance_m - worker.start_distance
    # 10 s from 30-90 % of the reference speed at 90-100 % pace: far more than an untrained policy
    policy_worker, policy_chunk = drive("train")
    policy_m = policy_worker.world.distance_m - policy_worker.start_distance
    assert demo_m.min() > 250.0 and demo_m.mean() > 2 * policy_m.mean()
    assert set(policy_chunk.transitions) == {"time_trial"}
    # the recorded actions are the AI's: full throttle or braking somewhere, steering both ways
    actions = chunk.transitions[DEMO_TABLE].action
    assert actions[:, 1].max() > 0.9 and actions[:, 0].min() < 0 < actions[:, 0].max()


def test_smoke_run_with_demonstrations_fills_samples_and_retires_the_demo_table(tmp_path):
    import os
    import subprocess
    import sys

    from mlflow.tracking import MlflowClient

    args = ["train", "experiment=smoke", "cluster.runner=inprocess", "trainer.max_epochs=5", "trainer.eval_every_epochs=4",
            "trainer.demo_share=0.5", "trainer.demo_decay_updates=300", "trainer.demo_task_share=0.5", "trainer.demo_floor=0"]
    proc = subprocess.run([sys.executable, "-m", "sophy.cli.main", *args], capture_output=True, text=True,
                          env={**os.environ, "SOPHY_RUNS_DIR": str(tmp_path)}, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    client = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    run = client.search_runs([client.get_experiment_by_name("oval").experiment_id])[0]
    size = [m.value for m in client.get_metric_history(run.info.run_id, "train.replay_size.demo")]
    drawn = [(m.step, m.value) for m in client.get_metric_history(run.info.run_id, "train.replay_batch.demo")]
    own = dict((m.step, m.value) for m in client.get_metric_history(run.info.run_id, "train.replay_size.time_trial"))
    assert max(size) > 0
    assert any(count > 0 for step, count in drawn if step < 150)  # sampled early on ...
    late = [count for step, count in drawn if step > 300 and own.get(step, 0) > 0]
    assert late and all(count == 0 for count in late)  # ... and not after its decay, once the agent has data
