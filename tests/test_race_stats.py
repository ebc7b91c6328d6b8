"""Race statistics on scripted PID-car situations with known answers, and the start and finish
of a race: a staggered grid without contact on every shipped track, cars that leave the field
at the flag, and stuck cars that retire."""

import numpy as np
import pytest

from sophy.env.race_stats import LeaderClock, RaceStats, standings
from sophy.race import Entry, Launch, grid_positions, run_race
from sophy.sim.car import get_car
from sophy.sim.ai import BuiltinAI, PIDDriver
from sophy.sim.track_io import get_track, track_names
from sophy.sim.world import World

# The oval: main_straight is s in [0, 200), turn_1 [200, 451).


def scripted(track, s, lateral, speed, target_lateral, steps):
    """Two or more PID cars holding ``target_lateral`` at their launch speeds; the stats."""
    n = len(s)
    w = World(track, get_car("gt3"), 1, n)
    w.reset(np.ones((1, n), bool), np.array([s]), np.array([lateral]), np.array([speed]))
    driver = PIDDriver(w, np.array([target_lateral]), np.array([speed]))
    stats = RaceStats(w)
    kinds = set()
    for _ in range(steps):
        w.step(driver.actions())
        stats.update()
        if w.contact.any():
            kinds.add(track.sections[w.section[0]].kind)
    return stats.per_car(), kinds


def test_rear_end_on_a_straight_is_the_fault_of_the_car_behind(tracks):
    got, kinds = scripted(tracks["oval"], [20.0, 40.0], [0.0, 0.0], [35.0, 20.0], [0.0, 0.0], 30)
    assert kinds == {"straight"}
    assert got["collisions"].tolist() == [1, 1]
    assert got["at_fault_collisions"].tolist() == [1, 0]
    assert got["passes"].tolist() == [0, 0]


def test_side_swipe_on_a_straight_is_the_fault_of_the_car_that_moved_across(tracks):
    got, kinds = scripted(tracks["oval"], [40.0, 40.5], [2.5, -2.5], [25.0, 25.0], [-2.5, -2.5], 30)
    assert kinds == {"straight"}
    assert got["collisions"].tolist() == [1, 1]
    assert got["at_fault_collisions"].tolist() == [1, 0]


def test_being_rear_ended_in_a_curve_is_no_fault(tracks):
    got, kinds = scripted(tracks["oval"], [260.0, 275.0], [0.0, 0.0], [30.0, 20.0], [0.0, 0.0], 30)
    assert kinds == {"curve"}
    assert got["collisions"].tolist() == [1, 1]
    assert got["at_fault_collisions"].tolist() == [1, 0]  # the car behind: any contact in a curve


def test_a_clean_pass(tracks):
    got, kinds = scripted(tracks["oval"], [20.0, 40.0], [2.5, -2.5], [35.0, 20.0], [2.5, -2.5], 50)
    assert kinds == set()
    assert got["passes"].tolist() == [1, 0] and got["clean_passes"].tolist() == [1, 0]
    assert got["collisions"].tolist() == [0, 0]


def test_a_pass_by_contact_is_a_pass_but_not_a_clean_one(tracks):
    got, _ = scripted(tracks["oval"], [36.0, 40.0], [2.5, -0.5], [30.0, 20.0], [0.0, -0.5], 60)
    assert got["passes"].tolist() == [1, 0] and got["clean_passes"].tolist() == [0, 0]
    assert got["at_fault_collisions"].tolist() == [1, 0]


def test_a_place_lost_again_within_the_hold_time_is_no_pass(tracks):
    w = World(tracks["oval"], get_car("gt3"), 1, 2)
    w.reset(np.ones((1, 2), bool), np.array([[40.0, 41.0]]), np.array([[2.5, -2.5]]), 20.0)
    stats = RaceStats(w, hold_s=2.0)
    driver = PIDDriver(w, np.array([[2.5, -2.5]]), np.array([[20.0, 20.0]]))
    for t in range(60):  # car 0 noses ahead for 1 s at a time, then drops back
        driver.speed[:] = (22.0, 20.0) if (t // 10) % 2 == 0 else (18.0, 20.0)
        w.step(driver.actions())
        stats.update()
    assert stats.passes.tolist() == [0, 0]


def test_at_fault_never_exceeds_collisions_in_a_random_pack(tracks):
    w = World(tracks["maggiore"], get_car("gt3"), 2, 10)
    rng = np.random.default_rng(3)
    s = rng.uniform(0, 60, (2, 10))
    w.reset(np.ones((2, 10), bool), s, rng.uniform(-4, 4, (2, 10)), rng.uniform(10, 40, (2, 10)))
    stats = RaceStats(w)
    touched = 0
    for _ in range(150):
        w.step(rng.uniform(-1, 1, (2, 10, 2)))
        stats.update()
        touched += int(w.contact.any())
        assert np.all(stats.at_fault_collisions <= stats.collisions)
    assert touched > 0 and stats.collisions.sum() > 0  # the pack did collide


def test_standings():
    place = standings(np.array([100.0, 300.0, 250.0, 90.0]), np.array([np.nan, 61.0, 60.0, np.nan]))
    assert place.tolist() == [3, 2, 1, 4]


def test_the_leader_clock_gives_the_time_since_the_front_passed_the_same_distance():
    # A car at 20 m/s from 100 m, one at 25 m/s from 50 m, and one at 10 m/s from 110 m that
    # leaves the race at t = 2 s (it led until the first car passed it at t = 1 s).
    clock = LeaderClock(np.array([100.0, 50.0, 110.0]), 20)
    for k in range(1, 11):
        t = 0.5 * k
        dist = np.array([100.0 + 20.0 * t, 50.0 + 25.0 * t, 110.0 + 10.0 * min(t, 2.0)])
        gap = clock.update(t, dist, np.array([True, True, k <= 4]))
        if k == 1:
            np.testing.assert_allclose(gap, [0.5, 0.5, 0.0], atol=1e-9)  # behind where the front began: the race's age
    # t = 5: the first car leads at 200 m; the second is at 175 m, which the front passed at
    # t = 3.75; the third stopped at 130 m, passed at t = 1.5, 0.5 s behind, and keeps that gap.
    np.testing.assert_allclose(gap, [0.0, 1.25, 0.5], atol=1e-9)


def test_a_gap_is_steady_through_the_race_and_the_flag(tracks):
    # Two PID cars at one speed in one lane, 30 m apart: 1.0 s behind all race long, and still 1.0 s when
    # the leader has taken the flag and stopped (a gap over the leader's speed jumped there).
    oval = tracks["oval"]
    car = get_car("gt3")
    entries = [Entry("lead", pid_offset_m=0.0, pid_speed_mps=30.0), Entry("second", pid_offset_m=0.0, pid_speed_mps=30.0)]
    launch = Launch(s=np.array([60.0, 30.0]), lateral=np.zeros(2), speed=np.array([30.0, 30.0]))
    res = run_race(oval, car, entries, laps=1, launch=launch, time_limit_s=400.0)
    cars = res.cars
    assert cars["finished"].all() and cars["collisions"].sum() == 0, cars
    gap = res.gap_s
    np.testing.assert_allclose(gap[:, 0], 0.0)
    flag_step = int(round(cars.loc[0, "race_time_s"] / 0.1)) - 1
    assert flag_step < len(gap) - 5  # the second car ran on after the leader's flag
    np.testing.assert_allclose(gap[10:, 1], 1.0, atol=0.03)
    assert np.abs(np.diff(gap[10:, 1])).max() < 0.02
    assert gap[-1, 1] == pytest.approx(cars.loc[1, "race_time_s"] - cars.loc[0, "race_time_s"], abs=0.11)


@pytest.mark.parametrize("name", track_names())
def test_eight_builtin_ai_cars_start_without_contact(name):
    track = get_track(name)
    car = get_car(track.default_car)
    s, lateral = grid_positions(track, 8, car_width_m=car.width_m)
    # no two grid slots overlap: apart by a car length along the track or a car width across
    ds = np.abs(np.mod(s[:, None] - s[None, :] + track.length_m / 2, track.length_m) - track.length_m / 2)
    dn = np.abs(lateral[:, None] - lateral[None, :])
    apart = (ds >= car.length_m + 1.0) | (dn >= car.width_m + 1.0)
    assert apart[~np.eye(8, dtype=bool)].all()
    res = run_race(track, car, [Entry("builtin_ai") for _ in range(8)], time_limit_s=10.0)
    assert res.cars["collisions"].sum() == 0, res.cars
    assert res.cars["distance_driven_m"].max() > 20.0  # the grid got going



def test_cars_leave_the_field_at_the_flag_and_a_stuck_car_retires(tracks):
    oval = tracks["oval"]
    car = get_car("gt3")
    entries = [Entry("builtin_ai") for _ in range(4)] + [Entry("stuck", pid_offset_m=-2.5, pid_speed_mps=0.0)]
    res = run_race(oval, car, entries, laps=1, retire_after_s=15.0)
    cars = res.cars
    stuck = cars.iloc[4]
    assert stuck["retired"] and not stuck["finished"] and stuck["place"] == 5
    assert cars.iloc[:4]["finished"].all() and not cars.iloc[:4]["retired"].any()
    assert (cars.iloc[:4]["laps"] == 1).all()  # nobody drives on after the flag
    # Distance driven is each car's own: every finisher drove a lap, the last one too; the stuck
    # car drove nothing, and the gap to the leader says how far behind it stopped.
    assert (cars.iloc[:4]["distance_driven_m"] > oval.length_m).all()
    assert stuck["distance_driven_m"] == pytest.approx(0.0, abs=0.5)
    lead = cars["gap_to_leader_m"].idxmin()
    assert cars.loc[lead, "gap_to_leader_m"] == 0.0
    assert stuck["gap_to_leader_m"] > oval.length_m * 0.9
    # the race ended when the last finisher took the flag, not at the time limit
    assert len(res.gap_s) * 0.1 == pytest.approx(cars["race_time_s"].max(), abs=0.11)


def test_a_finished_car_is_parked_out_of_contacts(tracks):
    oval = tracks["oval"]
    w = World(oval, get_car("gt3"), 1, 2)
    w.reset(np.ones((1, 2), bool), np.array([[100.0, 60.0]]), 0.0, np.array([[0.0, 30.0]]))
    w.deactivate(np.array([True, False]))  # car 0 took the flag and is parked on the line
    ai = BuiltinAI(w)
    stats = RaceStats(w)
    for _ in range(40):
        w.step(ai.actions())
        stats.update()
    assert w.distance_m[1] > 100.0  # car 1 drove through the parked car's place...
    assert stats.collisions.tolist() == [0, 0] and stats.passes.tolist() == [0, 0]  # ...untouched
    assert w.speed()[0] == 0.0


def test_ghost_cars_do_not_pass_each_other(tracks):
    w = World(tracks["oval"], get_car("gt3"), 1, 2)
    w.ghost[0] = True  # a time-trial world: the cars share the track without racing
    w.reset(np.ones((1, 2), bool), np.array([[20.0, 40.0]]), np.array([[2.5, -2.5]]), np.array([[35.0, 20.0]]))
    driver = PIDDriver(w, np.array([[2.5, -2.5]]), np.array([[35.0, 20.0]]))
    stats = RaceStats(w)
    for _ in range(50):
        w.step(driver.actions())
        stats.update()
    assert w.distance_m[0] > w.distance_m[1] and stats.passes.tolist() == [0, 0]


def test_the_unsporting_rule_against_its_slow_reference():
    from reference_env import swiping, unsporting as reference
    from sophy.env.race_stats import closes_in, fouls

    def unsporting(contact, kind, ahead, straight, li, lj, vi, vj):  # the compiled rule, pair by pair
        return np.array([bool(c) and fouls(int(k), bool(a), bool(s), closes_in(*x))
                         for c, k, a, s, *x in zip(contact, kind, ahead, straight, li, lj, vi, vj)])

    rng = np.random.default_rng(0)
    shape = (4000,)
    contact = rng.random(shape) < 0.8
    kind = rng.integers(0, 4, shape).astype(np.int8)
    ahead, straight = rng.random(shape) < 0.5, rng.random(shape) < 0.5
    li, lj, vi, vj = (rng.normal(0, 2, shape) for _ in range(4))
    lj[:50] = li[:50]  # side by side: no side to close in from
    got = unsporting(contact, kind, ahead, straight, li, lj, vi, vj)
    want = reference(contact, kind, ahead, straight, swiping(li, lj, vi, vj))
    np.testing.assert_array_equal(got, want)
    assert 0 < got.sum() < contact.sum()


def test_the_car_ahead_within_a_second_is_the_nearest_in_front_at_the_follower_s_speed(tracks):
    from sophy.race.run import NONE_AHEAD, car_ahead_within

    oval = tracks["oval"]
    L = oval.length_m
    # car 0 at 100 m, car 1 14.6 m on (10 m bumper to bumper), car 2 19.6 m on, car 3 behind the
    # line (wrapping: 30 m behind car 0), car 4 parked 5 m ahead of car 3
    s = np.array([100.0, 114.6, 119.6, 0.0, 0.0])
    s[3] = np.mod(70.0, L)
    s[4] = np.mod(79.6, L)
    speed = np.array([20.0, 9.0, 30.0, 40.0, 0.0])
    racing = np.array([True, True, True, True, False])
    got = car_ahead_within(oval, s, speed, racing, 4.6, 1.0)
    # car 0 (20 m/s: a reach of 20 m) sees car 1, 10 m on; car 1 (9 m/s) car 2, 0.4 m on
    assert got[0] == 1
    assert got[1] == 2  # 0.4 m bumper to bumper
    assert got[2] == NONE_AHEAD  # nobody within 30 m in front
    assert got[3] == 0  # the parked car 4 does not count; car 0 is 25.4 m away, within 40 m
    assert car_ahead_within(oval, s, np.array([20.0, 9.0, 30.0, 20.0, 0.0]), racing, 4.6, 1.0)[3] == NONE_AHEAD


def test_a_race_logs_each_change_of_order_and_how_long_a_faster_car_followed(tracks):
    from sophy.race.run import follow_share

    oval = tracks["oval"]
    car = get_car("gt3")
    # the slow car starts 20 m ahead, on the left; the fast one behind it, on the right, passes it

    entries = [Entry("slow", pid_offset_m=2.5, pid_speed_mps=20.0), Entry("fast", pid_offset_m=-2.5, pid_speed_mps=32.0)]
    launch = Launch(s=np.array([30.0, 10.0]), lateral=np.array([2.5, -2.5]), speed=np.array([20.0, 32.0]))
    res = run_race(oval, car, entries, laps=2, launch=launch)
    cars = res.cars
    assert cars["place"].tolist() == [2, 1] and cars["collisions"].sum() == 0
    changes = res.place_changes
    first = changes.iloc[:2]
    assert sorted(zip(first["entry"], first["from_place"], first["to_place"])) == [("fast", 2, 1), ("slow", 1, 2)]
    assert (first["lap"] == 1).all() and first["section"].iloc[0] in {s.name for s in oval.sections}
    # every car's last change leaves it at its place on the road
    for k, row in cars.iterrows():
        mine = changes[changes["car"] == k]
        assert mine["to_place"].iloc[-1] == row["road_place"]
    assert cars["mean_speed_mps"].iloc[1] > cars["mean_speed_mps"].iloc[0]
    # the fast car ran within 1 s behind the slow one until it was by; the slow one never
    # ran behind a car slower than itself (once lapped it follows the faster car, which is not slower)
    fast_mps, slow_mps = cars["mean_speed_mps"].iloc[1], cars["mean_speed_mps"].iloc[0]
    share = follow_share(res, 1, fast_mps)
    behind = (res.ahead[:, 1] == 0).mean()
    assert 0.0 < share < 0.5 and share == pytest.approx(behind, abs=0.02)
    assert follow_share(res, 0, slow_mps) == 0.0
    assert follow_share(res, 1, slow_mps) == 0.0  # nobody ahead of it was slower than the slow car
