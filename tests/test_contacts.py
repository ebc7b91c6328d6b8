"""Car contacts conserve momentum and never add energy; the fuzzed world keeps its invariants."""

import numpy as np
import pytest

from sophy.sim.car import car_names, get_car
from sophy.sim.fuzz import fuzz
from sophy.sim.track_io import get_track, track_names
from sophy.sim import kernel
from sophy.sim.kernel import CONTACT_FRICTION, CONTACT_RESTITUTION
from sophy.sim.world import World


def pair(track, s, lateral, speed, heading=(0.0, 0.0)):
    w = World(track, get_car("gt3"), 1, 2)
    w.reset(np.ones((1, 2), bool), np.array([s]), np.array([lateral]), np.array([speed]), np.array([heading]))
    return w


def kinetic_energy(w):
    """The cars' translational plus yaw kinetic energy (J)."""
    st = w.state
    return float(sum(kernel._energy(st.vx[k], st.vy[k], st.yaw_rate[k], w.consts) for k in range(w.n)))


def world_velocity(w):
    st = w.state
    return np.stack([st.vx * np.cos(st.yaw) - st.vy * np.sin(st.yaw), st.vx * np.sin(st.yaw) + st.vy * np.cos(st.yaw)], 1)


@pytest.mark.parametrize("case", ["head_on", "rear_end", "side_swipe", "offset_corner"])
def test_one_impulse_conserves_momentum_loses_energy_and_obeys_restitution(tracks, case):
    oval = tracks["oval"]
    if case == "head_on":
        w = pair(oval, (50.0, 54.0), (0.0, 0.0), (30.0, 30.0), (0.0, np.pi))
    elif case == "rear_end":
        w = pair(oval, (50.0, 54.4), (0.0, 0.0), (40.0, 20.0))
    elif case == "side_swipe":
        w = pair(oval, (50.0, 50.0), (1.0, -1.0), (30.0, 30.0), (-0.2, 0.0))
    else:
        w = pair(oval, (50.0, 53.8), (0.0, 1.6), (35.0, 25.0), (0.1, -0.1))
    w.state.yaw_rate[:] = (0.4, -0.3)
    st = w.state
    dx, dy = st.x[1] - st.x[0], st.y[1] - st.y[0]
    d = np.hypot(dx, dy)
    nx, ny = dx / d, dy / d
    rx, ry = dx / 2, dy / 2
    vel = np.zeros((2, 5))  # the kernel's rows: world vx, vy, yaw rate
    vel[:, :2], vel[:, 2] = world_velocity(w), st.yaw_rate
    ck = w.consts

    def closing():  # relative normal velocity of the contact points (j against i)
        pi = vel[0, :2] + vel[0, 2] * np.array([-ry, rx])
        pj = vel[1, :2] + vel[1, 2] * np.array([ry, -rx])
        return float((pj - pi) @ np.array([nx, ny]))

    def energy():
        return sum(kernel._energy(vel[k, 0], vel[k, 1], vel[k, 2], ck) for k in range(2))

    before_v, before_e, before_n = vel[:, :2].sum(0), energy(), closing()
    assert before_n < 0  # the cars close in
    kernel._impulse(vel, 0, 1, nx, ny, rx, ry, ck)
    assert energy() <= before_e * (1 + 1e-12)
    after_n = closing()
    assert -1e-9 <= after_n <= CONTACT_RESTITUTION * -before_n + 1e-9  # parting, at most e times as fast
    np.testing.assert_allclose(vel[:, :2].sum(0), before_v, atol=1e-9 * np.abs(vel[:, :2]).max())
    assert after_n == pytest.approx(-CONTACT_RESTITUTION * before_n, abs=1e-6)


@pytest.mark.parametrize("case", ["head_on", "rear_end", "side_swipe"])
def test_contact_steps_lose_energy_and_speed_up_a_car_only_by_the_impulse(tracks, case):
    oval = tracks["oval"]
    if case == "head_on":
        w, pedal = pair(oval, (50.0, 58.0), (0.0, 0.0), (20.0, 20.0), (0.0, np.pi)), (-1.0, -1.0)
    elif case == "rear_end":
        w, pedal = pair(oval, (50.0, 60.0), (0.0, 0.0), (40.0, 20.0)), (0.0, 0.0)
    else:
        w, pedal = pair(oval, (50.0, 50.5), (2.2, -2.2), (30.0, 30.0), (-0.15, 0.1)), (0.0, 0.0)
    touched = 0
    bound = (1 + CONTACT_RESTITUTION) * (1 + CONTACT_FRICTION) / 2  # |dv| per unit closing speed
    for _ in range(20):
        speed, energy = w.speed().copy(), kinetic_energy(w)
        relative = np.linalg.norm(world_velocity(w)[1] - world_velocity(w)[0])
        w.step(np.array([[[0.0, pedal[0]], [0.0, pedal[1]]]]))
        touched += int(w.contact.any())
        # coasting: the pair loses energy, and a car gains at most what the impulse can give
        assert kinetic_energy(w) <= energy + 1e-6
        assert np.all(w.speed() - speed <= bound * relative + 1e-6)
    assert touched > 0 and w.energy_gaining_contacts == 0


@pytest.mark.parametrize("name", track_names())
def test_a_twenty_car_pack_at_100_mps_gains_no_energy_through_contacts(name):
    track = get_track(name)
    car = get_car(track.default_car)
    w = World(track, car, 2, 20)
    rng = np.random.default_rng(1)
    w.reset(np.ones((2, 20), bool), rng.uniform(0, 60, (2, 20)), rng.uniform(-4, 4, (2, 20)), 100.0)
    contacts = 0
    for _ in range(150):
        w.step(np.stack([rng.uniform(-0.3, 0.3, (2, 20)), np.ones((2, 20))], -1))
        contacts += int(w.contact.any(axis=2).sum())
        assert w.speed().max() < 115.0  # before: packs reached 200-331 m/s
    assert contacts > 50 and w.energy_gaining_contacts == 0


@pytest.mark.parametrize("name", track_names())
def test_fuzz_reduced(name):
    track = get_track(name)
    got = fuzz(track, get_car(track.default_car), 8000, seed=7)
    assert got["nan"] == got["wall_crossings"] == got["energy_gaining_contacts"] == got["over_speed"] == 0, got
    assert got["contact_steps"] > 0


@pytest.mark.slow
def test_fuzz_a_million_car_steps_on_every_track_and_car():
    combos = [(t, c) for t in track_names() for c in car_names()]
    for k, (t, c) in enumerate(combos):
        got = fuzz(get_track(t), get_car(c), 10**6 // len(combos) + 1, seed=k)
        assert got["nan"] == got["wall_crossings"] == got["energy_gaining_contacts"] == got["over_speed"] == 0, (t, c, got)


def test_cars_crossing_on_a_bridge_do_not_touch(tmp_path):
    from sophy.sim.track_io import load_csv

    t = np.linspace(0, 2 * np.pi, 800, endpoint=False)  # a figure eight, crossing at the origin
    csv = tmp_path / "eight.csv"
    csv.write_text("\n".join(f"{400 * np.sin(a):.3f},{250 * np.sin(a) * np.cos(a):.3f},5,5" for a in t))
    eight = load_csv(csv)
    crossing = np.array([[1.0, eight.length_m / 2 + 1.0]])  # both passes through the origin
    w = World(eight, get_car("gt3"), 1, 2)
    w.reset(np.ones((1, 2), bool), crossing, 0.0, 20.0)
    assert np.hypot(w.state.x[0] - w.state.x[1], w.state.y[0] - w.state.y[1]) < 3.0  # one over the other
    w.step(np.zeros((1, 2, 2)))
    assert not w.contact.any()
    assert np.all(w.slipstream == 0.0)  # nor does one draft the other across the bridge
    # The track reports its one crossing, between the two passes through the origin.
    (a, b), = eight.crossings()
    assert min(a, eight.length_m - a) < 20.0 and abs(b - eight.length_m / 2) < 20.0
    w.reset(np.ones((1, 2), bool), np.array([[1.0, 4.0]]), 0.0, np.array([[25.0, 15.0]]))
    w.step(np.zeros((1, 2, 2)))
    assert w.contact.any()  # on the same level they still collide
