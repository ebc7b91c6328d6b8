"""The stewards on scripted cars with known answers: a rear-end and a side-swipe on a straight
(penalty for the car that caused it, weighted by closing speed; nothing for the car hit), a
light touch (a warning), a cut across a chicane (a penalty) against the same car on the line
(nothing), a car pushed off by another (excused), and the results after penalties."""

import numpy as np
import pytest

from sophy.core.errors import SophyInputError
from sophy.env.race_stats import RaceStats
from sophy.race.run import Entry, run_race
from sophy.race.stewards import (CUT, HEAVY_COLLISION, PUSHED_OFF, TRACK_LIMITS, Stewards, StewardsConfig,
                                      adjusted_standings, reference_clock)
from sophy.sim.car import get_car
from sophy.sim.ai import BuiltinAI, PIDDriver
from sophy.sim.reference import reference_lap
from sophy.sim.track_io import build_track
from sophy.sim.world import World

# The oval: main_straight is s in [0, 200), turn_1 [200, 451).


def judged(track, s, lateral, speed, target_lateral, steps, cfg=None):
    """PID cars holding ``target_lateral`` at their launch speeds; the stewards after ``steps``."""
    n = len(s)
    car = get_car("gt3")
    w = World(track, car, 1, n)
    w.reset(np.ones((1, n), bool), np.array([s]), np.array([lateral]), np.array([speed]))
    driver = PIDDriver(w, np.array([target_lateral]), np.array([speed]))
    stats = RaceStats(w)
    stewards = Stewards(w, stats, reference_lap(track, car), cfg)
    for _ in range(steps):
        w.step(driver.actions())
        stats.update()
        stewards.update()
    stewards.finish()
    return stewards


def test_a_rear_end_on_a_straight_is_penalised_by_closing_speed(tracks):
    heavy = judged(tracks["oval"], [20.0, 40.0], [0.0, 0.0], [35.0, 20.0], [0.0, 0.0], 30)
    assert heavy.penalties.tolist() == [1, 0] and heavy.warnings.tolist() == [0, 0]
    assert heavy.penalty_s.tolist() == [5.0, 0.0]
    (row,) = heavy.log().itertuples()
    assert row.incident == HEAVY_COLLISION and row.other == "2"
    assert row.closing_mps == pytest.approx(15.0, abs=0.5)  # 35 against 20 m/s
    normal = judged(tracks["oval"], [20.0, 40.0], [0.0, 0.0], [23.0, 20.0], [0.0, 0.0], 70)
    assert normal.penalty_s.tolist() == [2.0, 0.0]
    assert normal.log()["closing_mps"].iloc[0] == pytest.approx(3.0, abs=0.3)
    light = judged(tracks["oval"], [34.6, 40.0], [0.0, 0.0], [20.8, 20.0], [0.0, 0.0], 30)
    assert light.penalties.tolist() == [0, 0] and light.warnings.tolist() == [1, 0]


def test_a_side_swipe_on_a_straight_is_penalised_and_its_victim_is_not(tracks):
    st = judged(tracks["oval"], [40.0, 40.5], [2.5, -2.5], [25.0, 25.0], [-2.5, -2.5], 30)
    assert st.penalties.tolist() == [1, 0] and st.warnings.tolist() == [0, 0]
    assert st.log()["closing_mps"].iloc[0] > 1.0


def test_a_car_pushed_off_by_another_is_excused(tracks):
    # Car 1 moves across into car 2, which holds its line near the right edge and goes off.
    st = judged(tracks["oval"], [40.0, 40.5], [0.0, -6.8], [25.0, 25.0], [-11.0, -6.8], 50)
    log = st.log()
    assert (log.loc[log["car"] == "2", "incident"] == PUSHED_OFF).any()
    assert st.penalties[1] == 0 and st.warnings[1] == 0  # the victim
    assert st.penalties[0] == 1  # the car that pushed
    assert (log.loc[log["car"] == "1", "incident"] == TRACK_LIMITS).any()  # its own excursion is not excused


def test_no_stewards_judge_nothing(tracks):
    st = judged(tracks["oval"], [20.0, 40.0], [0.0, 0.0], [35.0, 20.0], [0.0, 0.0], 30, StewardsConfig(enabled=False))
    assert st.penalties.sum() == 0 and st.warnings.sum() == 0 and st.log().empty


CHICANE_OVAL = {"geometry": {"width_m": 12.0, "wall_offset_m": 6.0, "kerb_m": 1.0, "transition_m": 5.0, "segments": [
    {"straight": 200, "section": "main_straight", "kind": "straight"},
    {"arc": {"radius": 80, "angle": 180}, "section": "turn_1", "kind": "curve"},
    {"straight": 174, "section": "back_1", "kind": "straight"},
    {"arc": {"radius": 15, "angle": -60}, "section": "chicane", "kind": "chicane"},
    {"arc": {"radius": 15, "angle": 120}},
    {"arc": {"radius": 15, "angle": -60}},
    {"straight": 174, "section": "back_2", "kind": "straight"},
    {"arc": {"radius": 80, "angle": 180}, "section": "turn_2", "kind": "curve"},
    {"straight": 200, "section": "main_straight_end", "kind": "straight"}]}}


def straight_across(track, sa: float, sb: float, s: np.ndarray, limit_m: float) -> np.ndarray:
    """The lateral offset at arc length s of the straight world line from the centre at sa to the
    centre at sb (0 outside [sa, sb]), held within ``limit_m``."""
    pa = np.ravel(track.position(np.array([sa]), np.array([0.0])))
    pb = np.ravel(track.position(np.array([sb]), np.array([0.0])))
    x, y = track.position(s, np.zeros_like(s))
    h = track.interp(track.heading, s)
    d = (pb - pa) / np.linalg.norm(pb - pa)
    off = (d[0] * (pa[1] - y) - d[1] * (pa[0] - x)) / (d[0] * np.cos(h) + d[1] * np.sin(h))
    return np.where((s > sa) & (s < sb), np.clip(off, -limit_m, limit_m), 0.0)


def test_a_cut_across_a_chicane_is_penalised_and_the_same_car_on_the_line_is_not():
    track = build_track(CHICANE_OVAL, "chicane_oval")
    car = get_car("gt3")
    ref = reference_lap(track, car, use_disk=False)
    chicane = track.sections[track.section_index("chicane")]
    sa, sb = chicane.s_start - 50.0, chicane.s_end + 30.0
    results = {}
    for cut in (False, True):
        w = World(track, car, 1, 1)
        s0 = sa - 280.0  # on the line at 0.85 of the limit until sa (where the cut at 36 m/s gains)
        w.reset(np.ones((1, 1), bool), np.array([[s0]]), np.zeros((1, 1)), 0.85 * track.interp(ref.speed, np.array([[s0]])))
        ai = BuiltinAI(w, pace=0.85, skill_std=0.0, line_std_m=0.0, ref=ref)
        cutter = PIDDriver(w)
        stats = RaceStats(w)
        stewards = Stewards(w, stats, ref)
        through = None
        for t in range(150):
            a = ai.actions()
            if cut and sa < w.s[0] < sb:  # straight across the chicane at 36 m/s, over the grass
                target = w.s + np.clip(0.45 * w.speed() + 3.0, 6.0, 60.0)  # where a PID driver aims
                cutter.set_targets(straight_across(track, sa, sb, target, 9.0), 36.0)
                a = cutter.actions()
            w.step(a[None])
            stats.update()
            stewards.update()
            through = t if through is None and w.s[0] > sb + 50.0 else through
        stewards.finish()
        results[cut] = (stewards, through)
    line, cutter = results[False][0], results[True][0]
    assert line.log().empty
    assert results[True][1] < results[False][1]  # the cut did gain time
    assert cutter.log()["incident"].tolist() == [CUT] and cutter.penalties.tolist() == [1]
    assert cutter.log()["gain_s"].iloc[0] > 0.1


def test_the_reference_clock_counts_laps(tracks):
    track = tracks["oval"]
    ref = reference_lap(track, get_car("gt3"))
    clock = reference_clock(track, ref)
    lap = clock(np.array([track.length_m]))[0]
    assert lap == pytest.approx(ref.lap_time_s, rel=1e-3)
    assert clock(np.array([track.length_m + 100.0]))[0] == pytest.approx(lap + clock(np.array([100.0]))[0])
    assert clock(np.array([-100.0]))[0] == pytest.approx(clock(np.array([track.length_m - 100.0]))[0] - lap)


def test_places_after_penalties():
    # Finishers by race time plus penalty; the rest by distance less the penalty at their mean speed.
    place, total = adjusted_standings(np.array([3000.0, 3000.0, 2500.0, 2480.0]), np.array([3000.0, 3000.0, 2500.0, 2480.0]),
                                      np.array([100.0, 101.0, np.nan, np.nan]), np.array([2.0, 0.0, 2.0, 0.0]), 120.0)
    assert place.tolist() == [2, 1, 4, 3]  # 2500 m less 2 s at 20.8 m/s is behind 2480 m
    np.testing.assert_allclose(total[:2], [102.0, 101.0])
    assert np.isnan(total[2:]).all()


def test_a_race_table_holds_penalties_and_warnings(tracks):
    res = run_race(tracks["oval"], get_car("gt3"), [Entry("builtin_ai"), Entry("builtin_ai")], laps=1, seed=0,
                   time_limit_s=15.0)
    for col in ("penalties", "penalty_s", "warnings", "total_time_s", "road_place"):
        assert col in res.cars.columns
    assert list(res.incidents.columns[:4]) == ["time_s", "car", "incident", "decision"]


def test_bad_stewards_values_are_input_errors():
    with pytest.raises(SophyInputError):
        StewardsConfig(collision_penalty_s=-1.0)
    with pytest.raises(SophyInputError):
        StewardsConfig(heavy_mps=0.5, warn_below_mps=1.0)
