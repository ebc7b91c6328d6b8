"""The simulator, the built-in AI and the env against recorded runs.

- ``data/trajectories_racing_ai.npz`` (``trajectories.py``): every shipped track, 20-car worlds
  for 10 s, the built-in AI's actions and random ones;
- ``data/env_race_racing_ai.npz`` (``env_record.py``): 150 steps of a race with agents, AI
  opponents and delays: the observations, rewards and every reward component.

Both were recorded on an Intel Xeon (AVX-512) when the built-in AI became a racer (its speed
law, its slipstream passes, its standing starts). The random-action runs are bitwise those of
601b5ca (recorded on an AMD EPYC), so the physics did not change with the AI. They must hold on
any x86-64 CPU, and still catch a physics change, so each run is held as tightly as every CPU can
hold it, and no tighter:

- Every flag, contact part, index and lap count, and the AI's passing sides (its decisions),
  are exact everywhere.
- The compiled physics rounds the same on every CPU (numba builds it from the same scalar
  code), so the **random-action runs** are held bitwise. Sarthe's set-up smooths its geometry
  with ``np.convolve``, whose inner products go through OpenBLAS, and OpenBLAS's AVX-512 and
  AVX2 kernels sum in different orders: its random run drifts 2e-11 between the two.
- The **AI's runs** follow the reference lap, which numpy and OpenBLAS compute (a sparse solve,
  vectorised sums and transcendental functions), so it differs in its last bits from CPU to
  CPU, and the AI's feedback grows that. Measured against the recording with the AVX2
  numerics (``OPENBLAS_CORETYPE=Haswell NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL
  AVX512_SPR"``, which replays the AMD EPYC's recording of 601b5ca bitwise on an Intel Xeon):
  in the first ``AI_STEPS`` steps at most 1e-8 (Maggiore), 1e-6 (the oval), 6e-7 (Seaside,
  Sarthe); after that the racing grows it, to 2.5e-4 on the oval and 2e-4 at the Sarthe by 10 s,
  so the later steps are not held. A start moved by one ulp drifts at most 4e-9 in the held
  steps. A 0.1 % change to a lateral tyre constant moves them by 1e-2 or more within the first
  second. ``AI_TOL`` sits 100x above the largest drift and 100x below the smallest change.
- The **env race** drifts at most 5e-10 across the two numerics over its first ``ENV_STEPS``
  steps (its float32 observations bitwise there; 1e-9, and 3e-8 for a float32 observation
  rounding the other way, after them), 2e-12 from a start moved by one ulp; a 0.1 % change to
  any tyre constant moves those steps by 3e-5 (the longitudinal shape, which acts only under
  wheel slip) to 1e3 (grip). ``ENV_TOL`` leaves room for an observation rounding the other way
  (1.2e-7 at most) and sits 30x below the smallest change.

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
AI_TOL = 1e-4
AI_STEPS = 60  # the AI's runs are held for their first 6 s (the module docstring says why)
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


def _step_of(key: str) -> int:
    return int(key.rsplit("@", 1)[1]) if "@" in key else 0


def _run_mismatch(run, recorded, prefix, tol, steps=trajectories.STEPS) -> str | None:
    """Why a run is not its recording over its first ``steps`` steps (the per-step ``actions``
    too), or None."""
    keys = [k for k in recorded.files if k.startswith(prefix)]
    if not keys or set(keys) != {prefix + k for k in run}:
        return f"{prefix}: the run's arrays are not the recording's"
    for key in sorted(keys, key=_step_of):
        got, want = run[key.removeprefix(prefix)], recorded[key]
        if key.endswith("/actions"):
            got, want = got[:steps], want[:steps]
        elif (_step_of(key) or trajectories.STEPS) > steps:  # a state after the horizon, or a total of the run
            continue
        if why := _mismatch(key, got, want, tol):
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


def _held(track, driver):
    """The tolerance and the horizon (steps) a recorded run is held to."""
    if driver.startswith("ai"):
        return AI_TOL, AI_STEPS
    return RANDOM_TOL.get(track, 0.0), trajectories.STEPS


@pytest.fixture(scope="module")
def recorded():
    return np.load(DATA / "trajectories_racing_ai.npz")


@pytest.fixture(scope="module")
def env_recorded():
    return np.load(DATA / "env_race_racing_ai.npz")


@pytest.mark.parametrize("driver", trajectories.DRIVERS)
@pytest.mark.parametrize("track", TRACKS)
def test_recorded_trajectories(recorded, track, driver):
    run = trajectories.record(track, driver)
    assert not (why := _run_mismatch(run, recorded, f"{track}/{driver}/", *_held(track, driver))), why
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
        assert not (why := _run_mismatch(nudged, recorded, prefix, *_held(track, driver))), why
        for field in ("tyre_mu", "lat_shape_c"):
            changed = trajectories.record(track, driver, car=_changed(car, field))
            assert _run_mismatch(changed, recorded, prefix, *_held(track, driver)), f"{driver}: {field} 0.1 % off passed"
    changed = trajectories.record(track, "random", car=_changed(car, "long_shape_c"))
    assert _run_mismatch(changed, recorded, f"{track}/random/", *_held(track, "random")), "long_shape_c 0.1 % off passed"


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
        sides = np.stack([recorded[f"{track}/ai_mixed/pass_side@{s}"]
                          for s in range(trajectories.EVERY, last + 1, trajectories.EVERY)]).reshape(-1, 2, trajectories.N_CARS)
        assert (sides[:, 0] != 0).sum() > 25, track  # the AI's traffic rules decide in the mixed-pace runs
        assert not sides[:, 1].any(), track  # and never in the ghost world, whose cars it does not see


def test_recorded_env_race(env_recorded):
    got = env_record.kept(env_record.record())
    assert not (why := _env_mismatch(got, env_recorded)), why
    # The held steps are a real race: agents and AI cars touch and leave the track in them.
    comps = {k: env_recorded[k][:ENV_STEPS] for k in env_recorded.files if k.startswith("component/")}
    assert (comps["component/collision"] < 0).any() and (comps["component/off_course"] < 0).any()


def test_env_race_tolerance_holds_rounding_and_catches_physics(env_recorded):
    from sophy.sim.car import get_car

    nudged = env_record.kept(env_record.record(start_ulps=1))
    assert not (why := _env_mismatch(nudged, env_recorded)), why
    for field in ("tyre_mu", "long_shape_c"):
        changed = env_record.kept(env_record.record(car=_changed(get_car("gt3"), field)))
        assert _env_mismatch(changed, env_recorded), f"{field} 0.1 % off passed"
