"""The simulator, the built-in AI and the env against runs recorded on older commits.

- ``data/trajectories_601b5ca.npz`` (``trajectories.py``): every shipped track, 20-car worlds for
  10 s, the built-in AI's actions and random ones, recorded when the simulator still had its
  numpy twin, and the built-in AI was numpy too. Every float within 1e-8 (absolute below 1,
  relative above); every flag, contact part, index and lap count identical; the AI's actions
  within 1e-8 too and its passing sides identical (its decisions).
- ``data/env_race_e7e8e02.npz`` (``env_record.py``): 150 steps of a race with agents, AI
  opponents and delays, recorded before the race's set-up had one owner: the observations,
  rewards and every reward component.

The recorded and the replayed runs differ only where a library's sin/atan2/... rounds
differently, far below these tolerances.
"""

from pathlib import Path

import numpy as np
import pytest

import env_record
import trajectories

DATA = Path(__file__).parent / "data"
TOL = 1e-8


def _close(name, got, want, tol=TOL):
    got, want = np.asarray(got), np.asarray(want)
    assert got.shape == want.shape, f"{name}: shape {got.shape} != {want.shape}"
    if want.dtype.kind in "biu":
        assert np.array_equal(got, want), f"{name}: {int((got != want).sum())} entries differ"
        return
    assert np.array_equal(np.isnan(got), np.isnan(want)), f"{name}: NaN pattern differs"
    ok = ~np.isnan(want)
    err = np.abs(got[ok] - want[ok]) / np.maximum(1.0, np.abs(want[ok]))
    assert err.size == 0 or err.max() <= tol, f"{name}: off by {err.max():.2e} (tolerance {tol:g})"


@pytest.fixture(scope="module")
def recorded():
    return np.load(DATA / "trajectories_601b5ca.npz")


@pytest.mark.parametrize("driver", trajectories.DRIVERS)
@pytest.mark.parametrize("track", ["maggiore", "oval", "sarthe", "seaside"])
def test_trajectories_of_601b5ca(recorded, track, driver):
    run = trajectories.record(track, driver)
    prefix = f"{track}/{driver}/"
    keys = [k for k in recorded.files if k.startswith(prefix)]
    assert keys and set(keys) == {prefix + k for k in run}
    for key in sorted(keys, key=lambda k: int(k.rsplit("@", 1)[1]) if "@" in k else 0):
        _close(key, run[key.removeprefix(prefix)], recorded[key])
    # The run did what it was recorded to exercise.
    last = trajectories.STEPS
    assert run[f"contact@{last}"].dtype == bool
    assert int(run["energy_gaining_contacts"]) == 0


def test_recorded_runs_touch_walls_and_cars(recorded):
    """The random runs are a real check of every phase: on every track cars touch each other,
    hit walls and leave the track; the AI's runs cover the ground of a racing lap."""
    last = trajectories.STEPS
    for track in ("maggiore", "oval", "sarthe", "seaside"):
        run = f"{track}/random/"
        contacts = sum(recorded[f"{run}contact@{s}"].sum() for s in range(trajectories.EVERY, last + 1, trajectories.EVERY))
        assert contacts > 0 and recorded[f"{run}wall_time@{last}"].sum() > 0, track
        assert recorded[f"{run}off_course_time@{last}"].sum() > 0, track
        driven = recorded[f"{track}/ai/distance_m@{last}"] - recorded[f"{track}/ai/distance_m@{trajectories.EVERY}"]
        assert np.median(driven) > 300.0, track
        passing = sum((recorded[f"{track}/ai_mixed/pass_side@{s}"] != 0).sum()
                      for s in range(trajectories.EVERY, last + 1, trajectories.EVERY))
        assert passing > 50, track  # the AI's traffic rules decide in the mixed-pace runs


def test_env_race_of_e7e8e02():
    want = np.load(DATA / "env_race_e7e8e02.npz")
    got = env_record.kept(env_record.record())
    assert set(got) == set(want.files)
    for name in sorted(want.files):
        _close(name, got[name], want[name], tol=1e-6 if name == "obs" else TOL)
