"""The eight reward components on hand-computed cases, and the weight tables from config."""

import numpy as np
import pytest

from sophy.core.errors import SophyInputError
from sophy.env.rewards import COMPONENTS, RaceSnapshot, RewardComputer, RewardConfig, load_reward
from sophy.sim.car import get_car
from sophy.sim.world import CONTACT_FRONT, CONTACT_REAR, CONTACT_SIDE, World

AGENT = np.array([0])


def race(track, n_cars=1, s=(100.0,), speed=20.0, reward="maggiore"):
    w = World(track, get_car("gt3"), 1, n_cars)
    w.reset(np.ones((1, n_cars), bool), np.array([s]), speed=speed)
    before = RaceSnapshot.take(w)
    return w, before, RewardComputer(w, load_reward(reward))


def touch(w, i, j, kind_i, kind_j):
    w.contact[0, i, j] = w.contact[0, j, i] = True
    w.contact_kind[0, i, j], w.contact_kind[0, j, i] = kind_i, kind_j


def test_progress_and_its_off_course_mask(tracks):
    w, before, rc = race(tracks["oval"])
    w.distance_m[0] += 7.5
    assert rc.components(before, AGENT)["progress"][0] == pytest.approx(7.5)
    w.off_course[0] = True
    assert rc.components(before, AGENT)["progress"][0] == 0.0


def test_off_course_squared_and_linear_penalties_and_wall(tracks):
    w, before, rc = race(tracks["oval"], speed=30.0)  # 108 km/h
    w.off_course_time[0] += 0.05
    w.wall_time[0] += 0.1
    c = rc.components(before, AGENT)
    assert c["off_course"][0] == pytest.approx(-0.05 * 108.0**2)
    assert c["off_course_linear"][0] == pytest.approx(-0.05 * 108.0)
    assert c["wall"][0] == pytest.approx(-0.1 * 108.0**2)


def test_tyre_slip_penalty(tracks):
    w, before, rc = race(tracks["oval"])
    w.state.slip_ratio[0] = [0.5, -2.0, 0.0, 0.1]
    w.state.slip_angle[0] = [0.1, -0.2, 0.3, -0.05]
    want = -(0.5 * 0.1 + 1.0 * 0.2 + 0.0 + 0.1 * 0.05)
    assert rc.components(before, AGENT)["tyre_slip"][0] == pytest.approx(want)


def test_passing_inside_outside_and_leaving_the_window(tracks):
    # opponents at +30 (in), +60 (out, f = 40) and -15 (in, b = 20) metres
    w, before, rc = race(tracks["oval"], 4, s=(100.0, 130.0, 160.0, 85.0))
    w.distance_m[0] += 10.0  # the agent gains 10 m on everyone
    assert rc.components(before, AGENT)["passing"][0] == pytest.approx(20.0)  # +30 and -15 count
    # the car at -15 m falls to -25 m: it left the window during the step and still counts
    w, before, rc = race(tracks["oval"], 2, s=(100.0, 85.0))
    w.distance_m[0] += 10.0
    assert rc.components(before, AGENT)["passing"][0] == pytest.approx(10.0)
    # entirely outside the window on both sides of the step: nothing
    w, before, rc = race(tracks["oval"], 2, s=(100.0, 160.0))
    w.distance_m[1] -= 5.0
    assert rc.components(before, AGENT)["passing"][0] == 0.0
    # losing ground is a negative passing reward
    w, before, rc = race(tracks["oval"], 2, s=(100.0, 110.0))
    w.distance_m[1] += 4.0
    assert rc.components(before, AGENT)["passing"][0] == pytest.approx(-4.0)


def test_passing_window_is_configurable(tracks):
    w = World(tracks["oval"], get_car("gt3"), 1, 2)
    w.reset(np.ones((1, 2), bool), np.array([[100.0, 160.0]]), speed=20.0)
    before = RaceSnapshot.take(w)
    w.distance_m[0] += 10.0
    rc = RewardComputer(w, RewardConfig(ahead_m=70.0))
    assert rc.components(before, AGENT)["passing"][0] == pytest.approx(10.0)


def test_any_collision_and_rear_end_only_with_a_car_ahead(tracks):
    w, before, rc = race(tracks["oval"], 3, s=(100.0, 105.0, 95.0))
    c = rc.components(before, AGENT)
    assert c["collision"][0] == 0.0 and c["rear_end"][0] == 0.0
    w.state.vx[:] = [30.0, 25.0, 35.0]
    touch(w, 0, 2, CONTACT_REAR, CONTACT_FRONT)  # the car behind hits the agent
    c = rc.components(before, AGENT)
    assert c["collision"][0] == -1.0 and c["rear_end"][0] == 0.0
    touch(w, 0, 1, CONTACT_FRONT, CONTACT_REAR)  # the agent hits the car ahead at +5 m/s
    c = rc.components(before, AGENT)
    assert c["collision"][0] == -1.0  # a max, not a count
    assert c["rear_end"][0] == pytest.approx(-25.0)


def test_unsporting_on_a_straight_and_in_a_curve(tracks):
    oval = tracks["oval"]
    straight, curve = 50.0, 300.0  # main_straight and turn_1
    for s0, kind_agent, opp_offset, fires in [
        (straight, CONTACT_FRONT, +5.0, True),  # rear-ending a car ahead on a straight
        (straight, CONTACT_SIDE, +1.0, True),  # a sideswipe on a straight
        (straight, CONTACT_REAR, -5.0, False),  # being rear-ended on a straight
        (curve, CONTACT_SIDE, +1.0, True),  # any contact in a curve...
        (curve, CONTACT_FRONT, +5.0, True),
        (curve, CONTACT_REAR, -5.0, False),  # ...unless the agent was rear-ended
    ]:
        w, before, rc = race(oval, 2, s=(s0, s0 + opp_offset), reward="sarthe")
        assert oval.sections[w.section[0]].kind == ("straight" if s0 == straight else "curve")
        touch(w, 0, 1, kind_agent, CONTACT_REAR if kind_agent == CONTACT_FRONT else CONTACT_SIDE)
        got = rc.components(before, AGENT)["unsporting"][0]
        assert got == (-1.0 if fires else 0.0), (s0, kind_agent)


def test_sarthe_chicane_masks(tracks):
    sarthe = tracks["sarthe"]
    dunlop = sarthe.sections[sarthe.section_index("dunlop_chicane")]
    mid = 0.5 * (dunlop.s_start + dunlop.s_end)
    for s0, inside in ((mid, True), (2000.0, False)):
        w, before, rc = race(sarthe, 2, s=(s0, s0 + 10.0), speed=30.0, reward="sarthe")
        w.distance_m[0] += 5.0
        w.off_course_time[0] += 0.1
        c = rc.components(before, AGENT)
        assert c["passing"][0] == (0.0 if inside else pytest.approx(5.0))
        assert c["off_course_linear"][0] == pytest.approx(-0.1 * 108.0 * (2.0 if inside else 1.0))


def test_weights_come_from_config_and_total_is_the_weighted_sum(tracks):
    table = {
        "seaside": (1, 0.01, 0, 0.01, 0.25, 0.5, 5, 0.1, 0, 0),
        "maggiore_paper": (1, 0.01, 0, 0.01, 0.25, 0.5, 4, 0.1, 0, 0),  # Extended Data Table 1
        "maggiore": (1, 0.1, 0, 0.1, 0.25, 0.5, 4, 0.1, 0, 0),  # the CPU default: excursions 10x
        "sarthe": (1, 0, 5, 0.01, 0, 0.5, 5, 0.1, 5, 0),
    }
    for name, weights in table.items():
        cfg = load_reward(name)
        np.testing.assert_allclose(cfg.weights.as_array(), weights)
        assert (cfg.behind_m, cfg.ahead_m) == (20.0, 40.0)
    w, before, rc = race(tracks["oval"], 2, s=(100.0, 104.0), reward="maggiore")
    w.distance_m[0] += 3.0
    w.off_course_time[0] += 0.1
    touch(w, 0, 1, CONTACT_FRONT, CONTACT_REAR)
    c = rc.components(before, AGENT)
    assert set(c) == set(COMPONENTS)
    want = sum(weight * c[k][0] for k, weight in zip(COMPONENTS, table["maggiore"]))
    assert rc.total(c)[0] == pytest.approx(want)


def test_bad_reward_tables_are_input_errors():
    with pytest.raises(SophyInputError, match="unknown reward table"):
        load_reward("nowhere")
    with pytest.raises(SophyInputError, match="unknown component"):
        load_reward({"weights": {"colision": 2}})
    with pytest.raises(SophyInputError, match="must be a number"):
        load_reward({"weights": {"collision": "high"}})
