"""Scenario launches: team groups (several agent cars) and the staggered grid start."""

import numpy as np
import pytest

from sophy.core.errors import SophyInputError
from sophy.scenarios.launch import plan_scenario
from sophy.scenarios.spec import ScenarioSpec
from sophy.sim.car import get_car
from sophy.sim.reference import reference_lap


def test_a_team_grid_start_has_its_agents_and_no_overlapping_slots(tracks):
    track = tracks["maggiore"]
    ref = reference_lap(track, get_car("gt3"))
    spec = ScenarioSpec("team_start", agents=4, opponents=4, grid=True, groups_per_world=1, section="main_straight",
                        launch_before_m=0.0)
    plan = plan_scenario(spec, track, ref, 20, np.random.default_rng(0))
    assert plan.active.sum() == 8 and plan.agent.sum() == 4 and not plan.agent[~plan.active].any()
    s, n = plan.s[plan.active], plan.lateral[plan.active]
    ds = np.abs(np.mod(s[:, None] - s[None, :] + track.length_m / 2, track.length_m) - track.length_m / 2)
    dn = np.abs(n[:, None] - n[None, :])
    apart = (ds >= 5.6) | (dn >= 3.0)
    assert apart[~np.eye(8, dtype=bool)].all()
    assert np.all(plan.speed[plan.active] == 0.0)


def test_flying_team_groups_fill_the_world(tracks):
    track = tracks["oval"]
    ref = reference_lap(track, get_car("gt3"))
    plan = plan_scenario(ScenarioSpec("pack", agents=3, opponents=2), track, ref, 20, np.random.default_rng(1))
    assert plan.active.sum() == 20 and plan.agent.sum() == 12  # four groups of five


def test_group_sizes_are_checked():
    with pytest.raises(SophyInputError, match="agents"):
        ScenarioSpec("x", agents=0)
    with pytest.raises(SophyInputError, match="agents"):
        ScenarioSpec("x", agents=12, opponents=9)


# ---------------------------------------------------------------- task factory, mistakes, population
def _mix(**shares):
    from sophy.scenarios.spec import ScenarioMix

    return ScenarioMix.from_dict({"name": "m", "scenarios": [
        {"name": n, "share": s, "opponents": 1 if n != "solo" else 0} for n, s in shares.items()]})


def test_the_task_factory_warms_up_then_evaluates_first_then_draws_by_share():
    from sophy.scenarios.tasks import EVAL, TRAIN, WARMUP, TaskFactory

    f = TaskFactory(_mix(solo=0.75, duel=0.25), eval_every_epochs=2, mistake_share=0.0, seed=0)
    assert {f.next_task(0, 2, False).kind for _ in range(5)} == {WARMUP}  # replay not ready yet
    f.on_epoch(1)
    assert f.next_task(0, 2, True).kind == TRAIN  # epoch 1: no eval due
    f.on_epoch(2)
    assert f.next_task(1, 2, True).kind == TRAIN  # only worker 0 evaluates
    first = f.next_task(0, 2, True)
    assert first.kind == EVAL and first.eval_opponents == 0 and f.next_task(0, 2, True).kind == TRAIN
    f.on_epoch(4)
    assert f.next_task(0, 2, True).eval_opponents == 3  # evals alternate alone and in traffic
    draws = [f.next_task(1, 2, True).scenario for _ in range(4000)]
    assert draws.count("solo") / len(draws) == pytest.approx(0.75, abs=0.03)


def test_an_eval_spanning_worlds_issues_one_group_with_one_opponent_setting():
    from sophy.scenarios.tasks import EVAL, TRAIN, TaskFactory

    f = TaskFactory(_mix(solo=0.5, duel=0.5), eval_every_epochs=1, mistake_share=0.0, seed=0, eval_worlds=2)
    f.on_epoch(1)
    a, b = f.next_task(0, 1, True), f.next_task(0, 1, True)
    assert (a.kind, b.kind) == (EVAL, EVAL) and a.eval_group == b.eval_group == 1
    assert a.eval_parts == b.eval_parts == 2 and a.eval_opponents == b.eval_opponents == 0
    assert f.next_task(0, 1, True).kind == TRAIN
    f.on_epoch(2)
    c = f.next_task(0, 1, True)
    f.on_epoch(3)  # the next epoch while the eval's second world is not issued: the group stays whole
    d = f.next_task(0, 1, True)
    assert c.eval_group == d.eval_group == 2 and c.eval_opponents == d.eval_opponents == 3
    assert f.next_task(0, 1, True).kind == TRAIN


def test_mistake_memory_keeps_the_newest_points_and_feeds_mistake_tasks():
    from sophy.scenarios.tasks import MISTAKE, MistakeMemory, TaskFactory

    mem = MistakeMemory(3)
    for k in range(5):
        mem.add({"s": float(k)})
    assert [p["s"] for p in mem.points] == [2.0, 3.0, 4.0] and len(MistakeMemory(0).sample(4, np.random.default_rng(0))) == 0
    f = TaskFactory(_mix(solo=0.5, duel=0.5), mistake_share=0.5, mistake_slots=3, seed=1)
    f.on_epoch(1)
    assert all(f.next_task(1, 2, True).kind != MISTAKE for _ in range(50))  # none recorded yet
    f.mistakes.add({"s": 42.0})
    tasks = [f.next_task(1, 2, True) for _ in range(400)]
    mistakes = [t for t in tasks if t.kind == MISTAKE]
    assert len(mistakes) / len(tasks) == pytest.approx(0.5, abs=0.08)
    assert all(t.scenario == "solo" and t.points[0]["s"] == 42.0 for t in mistakes)  # the first table


def test_flying_launches_follow_the_spec_ranges(tracks):
    from sophy.scenarios.launch import plan_scenario
    from sophy.scenarios.spec import ScenarioSpec
    from sophy.sim.car import get_car
    from sophy.sim.reference import reference_lap

    t = tracks["maggiore"]
    ref = reference_lap(t, get_car("gt3"))
    spec = ScenarioSpec("duel", opponents=1, speed_frac=[0.5, 0.9], spacing_m=[8.0, 30.0])
    rng = np.random.default_rng(0)
    gaps, fracs, starts = [], [], []
    for _ in range(300):
        plan = plan_scenario(spec, t, ref, 2, rng)
        s = plan.s
        gaps.append(np.mod(s[0] - s[1], t.length_m))
        fracs.append(plan.speed[0] / ref.speed[int(s[0] / t.ds_m) % t.n_points])
        starts.append(s[0])
    assert 8.0 <= min(gaps) and max(gaps) <= 30.0 and np.mean(gaps) == pytest.approx(19.0, abs=1.5)
    assert 0.42 < min(fracs) and max(fracs) < 0.98 and np.mean(fracs) == pytest.approx(0.7, abs=0.03)
    # launches cover the whole lap: every tenth of it is used
    assert len(np.unique((np.array(starts) / t.length_m * 10).astype(int))) == 10


def test_the_population_draws_by_weight_and_keeps_the_newest_snapshots():
    from sophy.agent.config import QRSACConfig
    from sophy.scenarios.opponents import OpponentsConfig, Population

    cfg = OpponentsConfig()
    cfg.builtin_ai.weight, cfg.snapshots.weight, cfg.snapshots.keep = 0.5, 0.5, 2
    algo = QRSACConfig(hidden=[8, 8])
    pop = Population(cfg, 6, algo)
    assert pop.choices() == (["ai"], pytest.approx([1.0]))
    for epoch in (1, 2, 3):
        pop.add_snapshot(epoch, {})  # the weights are not loaded until a snapshot drives
    keys, p = pop.choices()
    assert keys == ["ai", "snapshot:2", "snapshot:3"]  # the oldest dropped
    assert p == pytest.approx([0.5, 0.25, 0.25])
