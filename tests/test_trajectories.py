"""The simulator, the built-in AI and the env against runs recorded on older commits.

- ``data/trajectories_601b5ca.npz`` (``trajectories.py``): every shipped track, 20-car worlds for
  10 s, the built-in AI's actions and random ones, recorded when the simulator still had its
  numpy twin, and the built-in AI was numpy too.
- ``data/env_race_e7e8e02.npz`` (``env_record.py``): 150 steps of a race with agents, AI
  opponents and delays, recorded before the race's set-up had one owner: the observations,
  rewards and every reward component.

Both were recorded on an AMD EPYC (AVX2). They must hold on any x86-64 CPU, and still catch a
physics change, so each run is held as tightly as every CPU can hold it, and no tighter:

- Every flag, contact part, index and lap count, and the AI's passing sides (its decisions),
  are exact everywhere.
- The compiled physics rounds the same on every CPU (numba builds it from the same scalar
  code), so the **random-action runs** are held bitwise. Sarthe's set-up smooths its geometry
  with ``np.convolve``, whose inner products go through OpenBLAS, and OpenBLAS's AVX-512 and
  AVX2 kernels sum in different orders: its random run drifts 2e-11 on an Intel Xeon.
- The **AI's runs** follow the reference lap, which numpy and OpenBLAS compute (a sparse
  solve, vectorised sums and transcendental functions), so it differs in its last bits from CPU
  to CPU, and the AI's feedback grows that. Measured on an Intel Xeon (AVX-512) against the
  recording, over the 10 s: at most 5e-8 (Maggiore), 2e-6 (the oval), 2.5e-5 (Sarthe), 4e-7
  (Seaside); a start moved by 1-3 ulps drifts at most 1e-9. A 0.1 % change to a lateral tyre
  constant moves them by 8e-3 or more within the first second, and by 3e-2 or more over the
  run. ``AI_TOL`` sits 40x above the largest drift and 8x below the smallest change.
- The **env race** is chaotic after its cars collide: the first 100 steps drift at most 1.5e-8
  on an Intel Xeon; the last 50 by 7e-3, and a start moved by 3 ulps drifts 1e-3 there too. So
  the first ``ENV_STEPS`` steps are held to ``ENV_TOL``, 60x the drift, where a 0.1 % change
  to any tyre constant moves them by 2e-5 (longitudinal shape) to 1e-1 (lateral grip) or more.

``test_tolerances_hold_rounding_and_catch_physics`` holds both halves of that claim.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import env_record
import trajectories

DATA = Path(__file__).parent / "data"
TRACKS = ("maggiore", "oval", "sarthe", "seaside")
AI_TOL = 1e-3
RANDOM_TOL = {"sarthe": 1e-9}  # 45x its measured drift; the others: 0, bitwise
ENV_TOL = 1e-6
ENV_STEPS = 100


def _mismatch(name, got, want, tol) -> str | None:
    """Why ``got`` is not ``want`` to ``tol`` (relative above 1, absolute below), or None."""
    got, want = np.asarray(got), np.asarray(want)
    if got.shape != want.shape:
        return f"{name}: shape {got.shape} != {want.shape}"
    if want.dtype.kind in "biu":
        return None if np.array_equal(got, want) else f"{name}: {int((got != want).sum())} entries differ"
    if not np.array_equal(np.isnan(got), np.isnan(want)):
        return f"{name}: NaN pattern differs"
    ok = ~np.isnan(want)
    err = np.abs(got[ok] - want[ok]) / np.maximum(1.0, np.abs(want[ok]))
    return None if err.size == 0 or err.max() <= tol else f"{name}: off by {err.max():.2e} (tolerance {tol:g})"


def _run_mismatch(run, recorded, prefix, tol) -> str | None:
    keys = [k for k in recorded.files if k.startswith(prefix)]
    if not keys or set(keys) != {prefix + k for k in run}:
        return f"{prefix}: the run's arrays are not the recording's"
    for key in sorted(keys, key=lambda k: int(k.rsplit("@", 1)[1]) if "@" in k else 0):
        if why := _mismatch(key, run[key.removeprefix(prefix)], recorded[key], tol):
            return why
    return None


def _env_mismatch(run, want) -> str | None:
    if set(run) != set(want.files):
        return "the env race's arrays are not the recording's"
    for name in sorted(want.files):
        # obs keeps every OBS_EVERY-th step from step 0; the rewards keep steps 1, 2, ...
        keep = ENV_STEPS // env_record.OBS_EVERY + 1 if name == "obs" else ENV_STEPS
        if why := _mismatch(name, run[name][:keep], want[name][:keep], ENV_TOL):
            return why
    return None


def _tol(track, driver):
    return AI_TOL if driver.startswith("ai") else RANDOM_TOL.get(track, 0.0)


@pytest.fixture(scope="module")
def recorded():
    return np.load(DATA / "trajectories_601b5ca.npz")


@pytest.fixture(scope="module")
def env_recorded():
    return np.load(DATA / "env_race_e7e8e02.npz")


@pytest.mark.parametrize("driver", trajectories.DRIVERS)
@pytest.mark.parametrize("track", TRACKS)
def test_trajectories_of_601b5ca(recorded, track, driver):
    run = trajectories.record(track, driver)
    assert not (why := _run_mismatch(run, recorded, f"{track}/{driver}/", _tol(track, driver))), why
    # The run did what it was recorded to exercise.
    last = trajectories.STEPS
    assert run[f"contact@{last}"].dtype == bool
    assert int(run["energy_gaining_contacts"]) == 0


def _changed(car, field):
    return dataclasses.replace(car, **{field: getattr(car, field) * 1.001})


@pytest.mark.parametrize("track", TRACKS)
def test_tolerances_hold_rounding_and_catch_physics(recorded, track):
    """The AI's runs pass with their start moved by one ulp (what another CPU's rounding does)
    and fail with a tyre constant 0.1 % off; the exact random runs catch even a constant the
    AI's runs barely feel (the longitudinal shape, which acts only under wheel slip)."""
    from sophy.sim.car import get_car
    from sophy.sim.track_io import get_track

    car = get_car(get_track(track).default_car)
    for driver in ("ai", "ai_mixed"):
        prefix = f"{track}/{driver}/"
        nudged = trajectories.record(track, driver, start_ulps=1)
        assert not (why := _run_mismatch(nudged, recorded, prefix, AI_TOL)), why
        for field in ("tyre_mu", "lat_shape_c"):
            changed = trajectories.record(track, driver, car=_changed(car, field))
            assert _run_mismatch(changed, recorded, prefix, AI_TOL), f"{driver}: {field} 0.1 % off passed"
    changed = trajectories.record(track, "random", car=_changed(car, "long_shape_c"))
    assert _run_mismatch(changed, recorded, f"{track}/random/", _tol(track, "random")), "long_shape_c 0.1 % off passed"


def test_recorded_runs_touch_walls_and_cars(recorded):
    """The random runs are a real check of every phase: on every track cars touch each other,
    hit walls and leave the track; the AI's runs cover the ground of a racing lap."""
    last = trajectories.STEPS
    for track in TRACKS:
        run = f"{track}/random/"
        contacts = sum(recorded[f"{run}contact@{s}"].sum() for s in range(trajectories.EVERY, last + 1, trajectories.EVERY))
        assert contacts > 0 and recorded[f"{run}wall_time@{last}"].sum() > 0, track
        assert recorded[f"{run}off_course_time@{last}"].sum() > 0, track
        driven = recorded[f"{track}/ai/distance_m@{last}"] - recorded[f"{track}/ai/distance_m@{trajectories.EVERY}"]
        assert np.median(driven) > 300.0, track
        passing = sum((recorded[f"{track}/ai_mixed/pass_side@{s}"] != 0).sum()
                      for s in range(trajectories.EVERY, last + 1, trajectories.EVERY))
        assert passing > 50, track  # the AI's traffic rules decide in the mixed-pace runs


def test_env_race_of_e7e8e02(env_recorded):
    got = env_record.kept(env_record.record())
    assert not (why := _env_mismatch(got, env_recorded)), why
    # The held steps are a real race: agents and AI cars touch and leave the track in them.
    comps = {k: env_recorded[k][:ENV_STEPS] for k in env_recorded.files if k.startswith("component/")}
    assert (comps["component/rear_end"] < 0).any() and (comps["component/off_course"] < 0).any()


def test_env_race_tolerance_holds_rounding_and_catches_physics(env_recorded):
    from sophy.sim.car import get_car

    nudged = env_record.kept(env_record.record(start_ulps=1))
    assert not (why := _env_mismatch(nudged, env_recorded)), why
    for field in ("tyre_mu", "long_shape_c"):
        changed = env_record.kept(env_record.record(car=_changed(get_car("gt3"), field)))
        assert _env_mismatch(changed, env_recorded), f"{field} 0.1 % off passed"
