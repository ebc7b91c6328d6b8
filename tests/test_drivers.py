"""Scripted drivers: the built-in AI laps cleanly and slower than the limit; PID holds its line."""

import numpy as np
import pytest

from sophy.sim.car import get_car
from sophy.sim.ai import BuiltinAI, PIDDriver
from sophy.sim.reference import reference_lap
from sophy.sim.world import World


@pytest.mark.parametrize("name", ["oval", "seaside", "maggiore", "sarthe"])
def test_builtin_ai_laps_clean_and_slower_than_reference(tracks, name):
    t = tracks[name]
    car = get_car(t.default_car)
    ref = reference_lap(t, car)
    w = World(t, car, 1, 3)
    # three cars in a close line just before the start line, each completing a timed lap
    w.reset(np.ones((1, 3), bool), s=t.length_m - np.array([[10.0, 40.0, 70.0]]), speed=25.0)
    ai = BuiltinAI(w, seed=2)
    steps = int(1.2 * ref.lap_time_s / t.ai_pace / 0.1)
    for _ in range(steps):
        w.step(ai.actions())
    assert np.all(w.off_course_time == 0.0)
    assert np.all(w.wall_time == 0.0)
    assert np.all(w.laps_completed >= 1)
    assert np.all(w.best_lap_time > ref.lap_time_s)


def test_builtin_ai_brakes_for_a_slow_car_ahead(tracks):
    t = tracks["oval"]
    w = World(t, get_car("gt3"), 1, 2)
    w.reset(np.ones((1, 2), bool), s=np.array([[500.0, 560.0]]), speed=np.array([[40.0, 15.0]]))
    ai = BuiltinAI(w, skill_std=0.0, line_std_m=0.0)
    pid = PIDDriver(w, offset_m=0.0, speed_mps=15.0)
    touched = False
    for _ in range(60):
        a = ai.actions()
        a[0, 1] = pid.actions()[0, 1]
        w.step(a)
        touched |= bool(w.contact[0, 0, 1])
    assert not touched
    # it either passed the slow car or sits behind it at a safe distance
    gap = np.mod(w.s[1] - w.s[0], t.length_m)
    assert gap > 4.0


@pytest.mark.parametrize("offset", [-3.0, 0.0, 3.0])
def test_pid_driver_holds_offset_and_speed(tracks, offset):
    t = tracks["maggiore"]
    w = World(t, get_car("gt3"), 1, 1)
    sec = t.sections[t.section_index("back_straight")]
    w.reset(np.ones((1, 1), bool), s=sec.s_start + 50.0, speed=30.0)
    pid = PIDDriver(w, offset_m=offset, speed_mps=45.0)
    for _ in range(100):
        w.step(pid.actions())
    assert abs(w.lateral[0] - offset) < 0.5
    assert abs(w.speed()[0] - 45.0) < 1.5


def test_the_ai_decides_for_the_cars_asked_as_for_all(tracks):
    """Asked for some cars, the AI gives each the action it gives when asked for all (each car's
    decision is its own), and zeros to the others."""
    track = tracks["maggiore"]
    world = World(track, get_car(track.default_car), 2, 10)
    i = np.arange(10)
    world.reset(np.ones((2, 10), bool), np.tile(-9.0 * i, (2, 1)), np.tile(np.where(i % 2, 1.5, -1.5), (2, 1)),
                np.tile(np.linspace(40.0, 25.0, 10), (2, 1)))
    ai = BuiltinAI(world, skill_std=0.08, seed=1)
    for _ in range(30):
        world.step(ai.actions())
    cars = np.array([1, 4, 12, 19])
    side = ai.pass_side.copy()
    every = ai.actions().reshape(-1, 2)
    ai.pass_side[:] = side
    some = ai.actions(cars).reshape(-1, 2)
    np.testing.assert_array_equal(some[cars], every[cars])
    assert not np.delete(some, cars, axis=0).any()
    assert np.abs(every).sum() > 0


def test_in_a_ghost_world_the_ai_drives_as_if_alone(tracks):
    """A time trial's cars pass through each other: the AI neither brakes for a slow ghost ahead
    nor holds a lane off one alongside, while in a racing world the same scene changes its action."""
    t = tracks["oval"]
    w = World(t, get_car("gt3"), 2, 2)
    scene = dict(s=np.array([[500.0, 530.0], [500.0, 530.0]]), lateral=np.zeros((2, 2)),
                 speed=np.array([[40.0, 15.0], [40.0, 15.0]]))
    w.reset(np.ones((2, 2), bool), **scene)
    w.ghost[1] = True
    ai = BuiltinAI(w, skill_std=0.0, line_std_m=0.0)
    both = ai.actions()
    alone_world = World(t, get_car("gt3"), 1, 1)
    alone_world.reset(np.ones((1, 1), bool), s=np.array([[500.0]]), lateral=np.zeros((1, 1)), speed=np.array([[40.0]]))
    alone = BuiltinAI(alone_world, skill_std=0.0, line_std_m=0.0).actions()
    np.testing.assert_allclose(both[1, 0], alone[0, 0], atol=1e-12)  # the ghost: as alone
    assert not np.allclose(both[0, 0], alone[0, 0])  # the racing world: it reacts to the slow car
