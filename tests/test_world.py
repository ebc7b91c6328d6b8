"""World behaviour: robustness, contacts, slipstream, off-course, laps, determinism."""

import numpy as np
import pytest

from sophy.sim.car import get_car
from sophy.sim.world import CONTACT_FRONT, CONTACT_REAR, World


def make(track, n_worlds=1, n_cars=2):
    return World(track, get_car(track.default_car), n_worlds, n_cars)


@pytest.mark.parametrize("name", ["oval", "seaside", "maggiore", "sarthe"])
def test_random_actions_stay_finite_and_inside_walls(tracks, name):
    t = tracks[name]
    w = make(t, n_worlds=5, n_cars=20)
    rng = np.random.default_rng(1)
    s = rng.uniform(0, t.length_m, (5, 20))
    w.reset(np.ones((5, 20), bool), s=s, lateral=rng.uniform(-3, 3, (5, 20)), speed=rng.uniform(0, 27, (5, 20)))
    for _ in range(1000):  # 5 x 20 x 1000 = 10^5 car-steps
        a = rng.uniform(-1, 1, (5, 20, 2))
        w.step(a)
        st = w.state
        for arr in (st.x, st.y, st.vx, st.vy, st.yaw_rate, st.tyre_load, st.slip_angle, w.s, w.lateral):
            assert np.all(np.isfinite(arr))
        idx = w.track_index
        assert np.all(w.lateral <= t.wall_left[idx] + 0.05)
        assert np.all(w.lateral >= -t.wall_right[idx] - 0.05)


def test_two_cars_driven_into_each_other_separate_with_rear_end_geometry(tracks):
    t = tracks["oval"]
    w = make(t, n_cars=2)
    # car 0 behind car 1 on the same line, much faster: a rear-end
    w.reset(np.ones((1, 2), bool), s=np.array([[20.0, 28.0]]), speed=np.array([[40.0, 20.0]]))
    seen = False
    for _ in range(10):
        w.step(np.array([[[0.0, 1.0], [0.0, 0.0]]]))
        if w.contact[0, 0, 1]:
            seen = True
            assert w.contact[0, 1, 0]
            assert w.contact_kind[0, 0, 1] == CONTACT_FRONT
            assert w.contact_kind[0, 1, 0] == CONTACT_REAR
            break
    assert seen
    # after contact resolution the two rectangles no longer overlap (centre gap >= length)
    gap = np.hypot(w.state.x[1] - w.state.x[0], w.state.y[1] - w.state.y[0])
    assert gap >= w.car.length_m - 0.05
    assert w.state.vx[1] > 20.0  # momentum went into the car ahead


def test_side_contact_geometry(tracks):
    from sophy.sim.world import CONTACT_SIDE

    t = tracks["oval"]
    w = make(t, n_cars=2)
    w.reset(np.ones((1, 2), bool), s=np.array([[50.0, 50.0]]), lateral=np.array([[1.5, -1.5]]), speed=30.0)
    for _ in range(10):
        w.step(np.array([[[-0.3, 0.0], [0.3, 0.0]]]))  # steer into each other
        if w.contact[0, 0, 1]:
            break
    assert w.contact[0, 0, 1]
    assert w.contact_kind[0, 0, 1] == CONTACT_SIDE and w.contact_kind[0, 1, 0] == CONTACT_SIDE


def penetration(w, i, j):
    """Separating-axis penetration depth of two car rectangles (0 when apart)."""
    hl, hw = w.car.length_m / 2, w.car.width_m / 2
    st = w.state
    c = [np.array([st.x[k], st.y[k]]) for k in (i, j)]
    axes = []
    for k in (i, j):
        axes += [np.array([np.cos(st.yaw[k]), np.sin(st.yaw[k])]), np.array([-np.sin(st.yaw[k]), np.cos(st.yaw[k])])]
    depth = np.inf
    for ax in axes:
        r = sum(hl * abs(ax @ axes[2 * m]) + hw * abs(ax @ axes[2 * m + 1]) for m in (0, 1))
        depth = min(depth, r - abs(ax @ (c[1] - c[0])))
    return max(depth, 0.0)


def test_overlap_is_resolved_and_never_grows(tracks):
    t = tracks["oval"]
    w = make(t, n_cars=3)
    # three cars launched overlapping each other
    w.reset(np.ones((1, 3), bool), s=np.array([[30.0, 32.0, 34.0]]), lateral=np.array([[0.0, 0.5, -0.5]]), speed=25.0)
    pairs = [(0, 1), (0, 2), (1, 2)]
    before = [penetration(w, i, j) for i, j in pairs]
    assert max(before) > 1.0
    for _ in range(5):
        w.step(np.zeros((1, 3, 2)))
        after = [penetration(w, i, j) for i, j in pairs]
        assert all(a <= b + 1e-9 for a, b in zip(after, before))
        before = after
    assert max(before) < 0.05


def test_slipstream_behind_not_beside(tracks):
    t = tracks["oval"]
    w = make(t, n_cars=3)
    # car 1 leads; car 0 is 15 m behind it on the same line; car 2 is beside car 1
    w.reset(np.ones((1, 3), bool), s=np.array([[600.0 - 15.0, 600.0, 600.0]]), lateral=np.array([[0.0, 0.0, 4.0]]), speed=60.0)
    lone = make(t, n_cars=1)
    lone.reset(np.ones((1, 1), bool), s=585.0, speed=60.0)
    v0 = w.state.vx[0]
    w.step(np.array([[[0, 0], [0, 0], [0, 0]]]))  # the step's slipstream is the one of its start
    lone.step(np.zeros((1, 1, 2)))
    assert w.slipstream[0] > 0.2
    assert w.slipstream[2] == 0.0
    assert w.slipstream[1] == 0.0
    # and it lowers drag: the follower accelerates harder than an identical lone car
    assert (w.state.vx[0] - v0) > (lone.state.vx[0] - v0) + 0.01


def test_off_course_with_three_tyres_out(tracks):
    t = tracks["oval"]
    w = make(t, n_cars=1)
    idx = 100
    edge = t.width_left[idx] + t.kerb_m
    s = t.s[idx]
    # centre just inside the line: only the two left tyres are out
    w.reset(np.ones((1, 1), bool), s=s, lateral=edge - 0.5)
    assert w.tyre_out[0].sum() == 2 and not w.off_course[0]
    # rotated 30 degrees towards the edge with the centre beyond it: three or four tyres out
    w.reset(np.ones((1, 1), bool), s=s, lateral=edge + 0.3, heading_offset=0.5)
    assert w.tyre_out[0].sum() >= 3 and w.off_course[0]
    w.step(np.zeros((1, 1, 2)))
    assert w.off_course_time[0] > 0


def test_wall_contact_slows_and_accumulates(tracks):
    t = tracks["oval"]
    w = make(t, n_cars=1)
    w.reset(np.ones((1, 1), bool), s=50.0, lateral=5.0, speed=40.0, heading_offset=0.4)
    for _ in range(10):
        w.step(np.array([[[0.0, 0.0]]]))
    assert w.wall_time[0] > 0
    assert w.state.vx[0] < 36.0
    assert w.lateral[0] <= t.wall_left[w.track_index[0]]


def test_determinism(tracks):
    t = tracks["maggiore"]
    runs = []
    for _ in range(2):
        w = make(t, n_worlds=2, n_cars=6)
        rng = np.random.default_rng(7)
        w.reset(np.ones((2, 6), bool), s=rng.uniform(0, 300, (2, 6)), speed=20.0)
        for _ in range(100):
            w.step(rng.uniform(-1, 1, (2, 6, 2)))
        runs.append(np.concatenate([w.state.x, w.state.y, w.state.vx, w.off_course_time]))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_lap_time_interpolated_within_step(tracks):
    t = tracks["oval"]
    w = make(t, n_cars=1)
    # a car launched just before the line crosses it, then completes one full lap
    w.reset(np.ones((1, 1), bool), s=t.length_m - 5.0, speed=20.0)
    from sophy.sim.ai import BuiltinAI

    ai = BuiltinAI(w, skill_std=0.0, line_std_m=0.0)
    laps = []
    for _ in range(1100):
        w.step(ai.actions())
        if w.lap_completed[0]:
            laps.append(w.last_lap_time[0])
    assert len(laps) >= 3
    assert all(np.isfinite(laps))
    assert abs(laps[2] - laps[1]) < 0.5  # flying laps repeat; the first started at 20 m/s
    assert laps[0] != round(laps[0], 1)  # not quantised to the 0.1 s step
    assert w.lap_valid[0] and w.best_lap_time[0] == min(laps)


def test_masked_reset_touches_only_selected_cars(tracks):
    t = tracks["oval"]
    w = make(t, n_worlds=2, n_cars=2)
    w.reset(np.ones((2, 2), bool), s=10.0, speed=10.0)
    for _ in range(5):
        w.step(np.tile([0.0, 1.0], (2, 2, 1)))
    before = w.state.x.copy()
    mask = np.array([[True, False], [False, False]])
    w.reset(mask, s=500.0, speed=0.0)
    assert w.state.x[0] != before[0]
    np.testing.assert_array_equal(w.state.x[1:], before[1:])
    assert abs(w.s[0] - 500.0) < 1.0


def test_banking_pushes_the_car_towards_the_low_side():
    from sophy.sim.track_io import build_track

    def oval(bank_deg):
        return build_track({"name": "banked", "geometry": {"width_m": 14, "segments": [
            {"straight": 300, "bank": bank_deg}, {"arc": {"radius": 80, "angle": 180}},
            {"straight": 300}, {"arc": {"radius": 80, "angle": 180}}]}})

    drift = []
    for bank in (0.0, 8.0):
        t = oval(bank)
        w = World(t, get_car("gt3"), 1, 1)
        w.reset(np.ones((1, 1), bool), s=100.0, speed=20.0)
        for _ in range(30):
            w.step(np.zeros((1, 1, 2)))
        drift.append(w.lateral[0])
    assert abs(drift[0]) < 0.05
    # Right edge raised: gravity pushes left; the tyres hold it at a small slip angle, so the
    # drift is slow (about 0.15 m in 3 s at 20 m/s on 8 degrees) but always to the left.
    assert drift[1] > drift[0] + 0.05
