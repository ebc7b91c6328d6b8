"""The built-in AI as a racer: its speed law reaches each corner's speed at the corner, a faster
AI passes a slower one on a straight without touching it, a car alongside is given room, and a
standing grid moves off together."""

import numpy as np
import pytest

from sophy.scenarios.launch import staggered_grid
from sophy.sim.car import get_car
from sophy.sim.ai import BuiltinAI
from sophy.sim.reference import reference_lap
from sophy.sim.track_io import build_track
from sophy.sim.world import World

#: Two 700 m straights joined by two hairpins (R15): the test's straight into a hairpin.
HAIRPINS = {"geometry": {"width_m": 12.0, "wall_offset_m": 5.0, "kerb_m": 1.0, "transition_m": 20.0, "segments": [
    {"straight": 350, "section": "main_straight", "kind": "straight"},
    {"arc": {"radius": 15, "angle": 180}, "section": "hairpin_1", "kind": "curve"},
    {"straight": 700, "section": "back_straight", "kind": "straight"},
    {"arc": {"radius": 15, "angle": 180}, "section": "hairpin_2", "kind": "curve"},
    {"straight": 350, "section": "main_straight_end", "kind": "straight"}]}}


@pytest.fixture(scope="module")
def hairpins():
    track = build_track(HAIRPINS, "hairpins")
    car = get_car("gt3")
    return track, car, reference_lap(track, car, use_disk=False)


def _world(track, car, s, lateral, speed):
    n = len(s)
    world = World(track, car, 1, n)
    world.reset(np.ones((1, n), bool), np.array([s], float), np.array([lateral], float), np.array([speed], float))
    return world


@pytest.mark.parametrize("pace", [0.9, 1.0])
def test_the_speed_law_reaches_the_corner_speed_at_the_corner(hairpins, pace):
    """Full throttle down the back straight, then braking at the profile's own rate: at the
    hairpin's slowest point the car is within 1 m/s of its target, and it did not brake early
    (the old law read its target 0.8 s ahead and crawled into every corner)."""
    track, car, ref = hairpins
    hairpin = track.sections[track.section_index("hairpin_2")]
    apex_s = hairpin.s_start + float(np.argmin(track.interp(ref.speed, np.linspace(hairpin.s_start, hairpin.s_end, 200)))) \
        / 199 * (hairpin.s_end - hairpin.s_start)
    start = track.sections[track.section_index("back_straight")].s_start
    world = _world(track, car, [start + 20.0], [float(track.interp(ref.offset, np.array([start + 20.0]))[0])],
                   [pace * float(track.interp(ref.speed, np.array([start + 20.0]))[0])])
    ai = BuiltinAI(world, pace=pace, skill_std=0.0, line_std_m=0.0, ref=ref, speed=ref.speed)  # the profile it follows
    seen = []
    while world.s[0] < apex_s + 20.0:
        a = ai.actions()
        seen.append((float(world.s[0]), float(world.speed()[0]), float(a[0, 0, 1])))
        world.step(a)
    s, v, pedal = map(np.array, zip(*seen))
    target = pace * track.interp(ref.speed, s)
    at_apex = np.argmin(np.abs(s - apex_s))
    assert abs(v[at_apex] - target[at_apex]) < 1.0, (v[at_apex], target[at_apex])
    # Full throttle to the braking point: it brakes (pedal under -0.5) no earlier than a step and
    # a half of travel before the profile starts to fall (it reads its target 0.1 s ahead) ...
    falls = s[np.flatnonzero((np.diff(target) < -0.05) & (s[1:] < apex_s))[0]]
    brakes = s[np.flatnonzero(pedal < -0.5)[0]]
    assert falls - brakes < 1.5 * 0.1 * v.max(), (falls, brakes)
    assert np.all(pedal[s < brakes - 1.0] > 0.5)
    # ... and through the braking zone it runs the profile, braking at its rate, not coasting.
    zone = (s >= falls) & (s <= apex_s)
    assert np.all(np.abs(v[zone] - target[zone]) < 2.5), float(np.abs(v[zone] - target[zone]).max())
    assert np.median(pedal[zone]) < -0.3
    assert world.off_course_time[0] == 0.0 and world.wall_time[0] == 0.0


def test_a_faster_ai_passes_a_slower_one_on_a_straight_without_contact(hairpins):
    track, car, ref = hairpins
    start = track.sections[track.section_index("back_straight")].s_start
    # The slow car 25 m ahead at the start of the straight; the fast one catches it out of the hairpin.
    s = [start + 40.0, start + 15.0]
    lateral = [float(track.interp(ref.offset, np.array([x]))[0]) for x in s]
    world = _world(track, car, s, lateral, [30.0, 30.0])
    ai = BuiltinAI(world, skill_std=0.0, line_std_m=0.0, ref=ref)
    ai.pace[:] = (0.75, 1.0)
    passed_at, touched = None, False
    for _ in range(600):
        world.step(ai.actions())
        touched |= bool(world.contact.any())
        if passed_at is None and world.distance_m[1] > world.distance_m[0] + car.length_m:
            passed_at = track.sections[int(world.section[1])].kind
    assert passed_at == "straight" and not touched
    assert world.off_course_time.sum() == 0.0 and world.wall_time.sum() == 0.0


def test_a_car_alongside_is_given_room(hairpins):
    """Two AI cars of the same pace start side by side down the main straight into the first
    hairpin, where the racing line of each runs through the other: neither steers into the
    other, they never touch, and while they overlap there is daylight between them (the car
    ahead turning in leaves 0.14 m at the least, the car behind giving way)."""
    track, car, ref = hairpins
    world = _world(track, car, [60.0, 60.0], [2.5, -2.5], [40.0, 40.0])
    ai = BuiltinAI(world, pace=0.9, skill_std=0.0, line_std_m=0.0, ref=ref)
    gaps = []
    for _ in range(300):
        world.step(ai.actions())
        assert not world.contact.any()
        if abs(world.s[0] - world.s[1]) < car.length_m:  # overlapping
            gaps.append(abs(world.lateral[0] - world.lateral[1]))
    assert len(gaps) > 20 and min(gaps) > car.width_m + 0.1, min(gaps)
    assert world.off_course_time.sum() == 0.0


def test_a_standing_grid_moves_off_together(tracks):
    """20 AI cars on a standing grid, two by two: every car is moving within 3 s and has driven
    50 m within 10 s, and nobody touches on the way (cars used to wait for the car ahead to
    clear, one at a time, and 12 of 20 never started)."""
    track = tracks["maggiore"]
    car = get_car(track.default_car)
    s, lateral = staggered_grid(track, 20, car_width_m=car.width_m)
    world = _world(track, car, s, lateral, np.zeros(20))
    ai = BuiltinAI(world, seed=0)
    for step in range(100):
        world.step(ai.actions())
        assert not world.contact.any(), step
        if step == 29:
            assert np.all(world.speed() > 2.0), world.speed()
    driven = world.distance_m - s
    assert driven.min() > 50.0, driven
