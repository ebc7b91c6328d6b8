"""The compiled frame loop (``sim/kernel.py``) against the numpy path, which stays the reference.

Each shipped track (and each real circuit under ``../shared/tracks`` when present): two worlds of
20 cars from a tight, staggered grid, 10 s (100 steps) in lockstep. The built-in AI of the numpy
world drives both, with noise on top so that cars touch, hit walls and leave the track. World 1
is a ghost world (no contacts, no slipstream), one car retires at 3 s, and every car's action
reaches it after a random input delay (held actions for 0-6 frames).

Tolerance: every float within 1e-8 of the reference, absolute below 1 and relative above (m,
m/s, rad, s; a 5 kN tyre load within 5e-5 N); every flag,
contact part, index and lap count identical. The two paths keep the same order of operations,
so they differ only where the libraries' sin/atan2/... round differently: about 1e-13 here.
"""

from pathlib import Path

import numpy as np
import pytest

from sophy.sim.car import get_car
from sophy.sim.drivers import BuiltinAI
from sophy.sim.track_io import get_track, track_names
from sophy.sim.world import World

REAL = Path(__file__).resolve().parents[2] / "shared" / "tracks"
CIRCUITS = ("Monza", "Suzuka", "Silverstone", "Spa")
TOL = 1e-8
FLOATS = ("s", "lateral", "track_heading", "distance_m", "slipstream", "off_course_time", "wall_time",
          "lap_off_course_time", "surface_grip", "_rel_cos", "_rel_sin", "last_lap_time", "best_lap_time")
STATE = ("x", "y", "yaw", "vx", "vy", "yaw_rate", "steer", "ax", "ay", "tyre_load", "slip_angle", "slip_ratio",
         "throttle", "brake")
EXACT = ("track_index", "section", "tyre_out", "off_course", "wall_contact", "contact", "contact_kind", "active",
         "laps_completed", "lap_completed")


def _lockstep(track, steps=100, seed=0):
    car = get_car(track.default_car)
    ref, fast = (World(track, car, 2, 20, seed=seed, backend=b) for b in ("numpy", "numba"))
    rng = np.random.default_rng(seed)
    i = np.arange(20)
    s = np.stack([-8.0 * i - 30.0, -8.0 * i - 34.0])
    lateral = np.tile(np.where(i % 2 == 0, 1.8, -1.8), (2, 1))
    speed = np.tile(np.linspace(45.0, 25.0, 20), (2, 1))
    for w in (ref, fast):
        w.ghost[1] = True
        w.reset(np.ones((2, 20), bool), s, lateral, speed)
    ai = BuiltinAI(ref, seed=seed)
    seen = {"contacts": 0, "walls": 0, "off_course": 0, "max_error": 0.0}
    held = np.zeros((2, 20, 2))
    for step in range(steps):
        if step == 30:
            for w in (ref, fast):
                w.deactivate(np.eye(2, 20, 5, dtype=bool))
        actions = np.clip(ai.actions() + rng.normal(0.0, 0.25, (2, 20, 2)), -1, 1)
        hold = rng.integers(0, 7, 40)
        for w in (ref, fast):
            w.step(actions, held_actions=held, hold_frames=hold)
        held = actions
        seen["max_error"] = max(seen["max_error"], _compare(ref, fast, step))
        seen["contacts"] += int(ref.contact.sum())
        seen["walls"] += int(ref.wall_contact.sum())
        seen["off_course"] += int(ref.off_course.sum())
    assert ref.energy_gaining_contacts == fast.energy_gaining_contacts == 0
    return seen


def _compare(ref, fast, step):
    worst = 0.0
    for name in STATE:
        a, b = getattr(ref.state, name), getattr(fast.state, name)
        worst = max(worst, _close(a, b, f"state.{name}", step))
    for name in FLOATS:
        worst = max(worst, _close(getattr(ref, name), getattr(fast, name), name, step))
    for name in EXACT:
        assert np.array_equal(getattr(ref, name), getattr(fast, name)), f"{name} differs at step {step}"
    return worst


def _close(a, b, name, step):
    assert np.array_equal(np.isnan(a), np.isnan(b)), f"{name}: NaN pattern differs at step {step}"
    err = float(np.nanmax(np.abs(a - b) / (1.0 + np.abs(a)), initial=0.0))
    assert err <= TOL, f"{name} differs by {err:.3g} (relative above 1) at step {step}"
    return err


@pytest.mark.parametrize("name", track_names())
def test_compiled_step_matches_numpy_on_every_shipped_track(name):
    seen = _lockstep(get_track(name))
    assert seen["contacts"] > 0 and seen["walls"] + seen["off_course"] > 0, seen  # the race touched every phase


@pytest.mark.parametrize("name", CIRCUITS)
def test_compiled_step_matches_numpy_on_the_real_circuits(name):
    path = REAL / f"{name}.csv"
    if not path.is_file():
        pytest.skip(f"{path} is absent")
    seen = _lockstep(get_track(str(path)))
    assert seen["contacts"] > 0, seen


def test_a_lost_car_is_found_by_the_global_search_on_both_paths(tracks):
    track = tracks["maggiore"]
    ref, fast = (World(track, get_car("gt3"), 1, 2, backend=b) for b in ("numpy", "numba"))
    for w in (ref, fast):
        w.reset(np.ones((1, 2), bool), np.array([[100.0, 110.0]]), speed=20.0)
        w.state.x[0] += 0.3 * track.length_m / 10  # teleported far beyond the local search window
        w.step(np.zeros((1, 2, 2)))
    _compare(ref, fast, 0)
    assert abs(fast.s[0] - 100.0) > 50.0


def test_backend_is_checked(tracks, monkeypatch):
    with pytest.raises(ValueError, match="backend"):
        World(tracks["oval"], get_car("gt3"), backend="cuda")
    monkeypatch.setenv("SOPHY_SIM_BACKEND", "fortran")
    with pytest.raises(ValueError, match="SOPHY_SIM_BACKEND"):
        World(tracks["oval"], get_car("gt3"))
    monkeypatch.setenv("SOPHY_SIM_BACKEND", "numpy")
    assert World(tracks["oval"], get_car("gt3")).backend == "numpy"
