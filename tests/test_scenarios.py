"""Scenario launches: team groups (several agent cars) and the staggered grid start."""

import numpy as np
import pytest

from sophy.core.errors import SophyInputError
from sophy.scenarios.launch import plan_scenario
from sophy.scenarios.spec import ScenarioSpec
from sophy.sim.car import get_car
from sophy.sim.limit import reference_lap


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
