"""Lap telemetry: one flying lap of a driver beside the teacher's and the reference lap's.

Each driver runs alone on the track from a standing start; its second lap is the flying lap
recorded: the station along the centre line, the time into the lap and the speed at every step.
Against the reference lap (the point-mass limit of ``sophy.sim.reference``) and the teacher (the
built-in AI without skill noise at its fastest clean pace), :func:`section_table` gives each
named section's time and the deltas, and :func:`gap_s` the gap in time against distance::

    laps = compare_laps(track, car, driver, features)      # {"driver": LapTrace, "teacher": ...}
    table = section_table(track, laps)                      # one row per section
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from sophy.core.errors import CheckpointError
from sophy.env.features import FeatureConfig
from sophy.env.rewards import RewardConfig
from sophy.scenarios.hybrid import bind, drive
from sophy.race import Lineup, Race
from sophy.scenarios.teacher import fastest_clean_pace
from sophy.sim.car import CarParams
from sophy.sim.reference import ReferenceLap, reference_lap
from sophy.sim.track import Track
from sophy.sim.world import STEP_DT


@dataclass
class LapTrace:
    """One lap: the centre-line station (m from the line), the time into the lap (s) and the
    speed (m/s) at each step, its time and whether it stayed on the track."""

    name: str
    s: np.ndarray
    t: np.ndarray
    speed: np.ndarray
    lap_s: float
    clean: bool

    def time_at(self, stations: np.ndarray) -> np.ndarray:
        """The time into the lap at which the car passed each station (m)."""
        s = np.concatenate([[0.0], self.s, [self.s[-1] + 1e-6]])
        t = np.concatenate([[0.0], self.t, [self.lap_s]])
        keep = np.concatenate([[True], np.diff(s) > 0])  # a station passed once, in order
        return np.interp(stations, np.maximum.accumulate(s)[keep], t[keep])


def reference_trace(track: Track, ref: ReferenceLap) -> LapTrace:
    """The reference lap as a trace: its speed profile at the track's stations."""
    t = np.concatenate([[0.0], np.cumsum(ref.point_times())[:-1]])
    return LapTrace("reference", track.s.copy(), t, ref.speed.copy(), float(ref.lap_time_s), True)


def drive_lap(track: Track, car: CarParams, name: str, driver=None, pace: float | None = None,
              features: FeatureConfig | None = None, seed: int = 0, ref: ReferenceLap | None = None) -> LapTrace:
    """The flying (second) lap of ``driver`` (a Policy or hybrid driver), or without one of the
    built-in AI at ``pace`` with no skill noise (the teacher). ``clean`` is False when the lap
    was invalid (off the track) or never completed in the time allowed."""
    ref = ref or reference_lap(track, car)
    race = Race(track, car, 1, 1, RewardConfig(), ref, features=features, seed=seed)
    agent = driver is not None
    race.launch(np.array([0]), 0.0, float(ref.offset[0]), 0.0, 0.0, agent=np.array([agent]), ghost=True)
    if agent:
        bind(driver, race.world, ref)
    else:
        race.drivers.ai.skill_std, race.drivers.ai.line_std_m = 0.0, 0.0
        race.seat(np.array([0]), Lineup.of(ai=(np.array([0]), np.array([pace]))))
    world = race.world
    obs = race.observe()
    s, t, v = [], [], []
    lap_time, clean, laps_done = float("nan"), False, 0
    for _ in range(int(3.0 * ref.standing_lap_time_s / STEP_DT) + 200):
        actions = drive(driver, obs, race.agent_cars).reshape(-1, 2) if agent else np.zeros((0, 2))
        step = race.step(actions)
        obs = step.obs
        if laps_done == 1:  # the flying lap: from the first crossing of the line to the second
            s.append(float(world.s[0]))
            t.append(t[-1] + STEP_DT if t else STEP_DT)
            v.append(float(race.speed()[0]))
        if world.laps_completed[0] > laps_done:
            laps_done += 1
            if laps_done == 2:
                lap_time, clean = float(world.last_lap_time[0]), bool(world.lap_valid[0])
                break
    if not s:
        return LapTrace(name, np.zeros(1), np.zeros(1), np.zeros(1), float("nan"), False)
    s_arr = np.asarray(s)
    s_arr[np.arange(s_arr.size) > np.argmax(s_arr)] = track.length_m  # the step over the line
    return LapTrace(name, s_arr, np.asarray(t), np.asarray(v), lap_time, bool(clean and np.isfinite(lap_time)))


def compare_laps(track: Track, car: CarParams, driver, features: FeatureConfig | None = None,
                 teacher_pace: float | None = None, seed: int = 0) -> dict[str, LapTrace]:
    """The driver's flying lap, the teacher's (at ``teacher_pace``; None: its fastest clean
    pace) and the reference lap, by name."""
    ref = reference_lap(track, car)
    pace = fastest_clean_pace(track, car).pace if teacher_pace is None else teacher_pace
    return {
        "driver": drive_lap(track, car, "driver", driver, features=features, seed=seed, ref=ref),
        "teacher": drive_lap(track, car, "teacher", pace=pace, seed=seed, ref=ref),
        "reference": reference_trace(track, ref),
    }


def gap_s(laps: dict[str, LapTrace], against: str, stations: np.ndarray) -> np.ndarray:
    """The driver's time into the lap minus ``against``'s, at each station (s; < 0: ahead)."""
    return laps["driver"].time_at(stations) - laps[against].time_at(stations)


def section_table(track: Track, laps: dict[str, LapTrace]) -> pd.DataFrame:
    """One row per named section: its span, each lap's time through it, and the driver's delta
    to the teacher and to the reference (s; < 0: the driver gains there)."""
    rows = []
    length = track.length_m
    for sec in track.sections:
        start, end = sec.s_start, (sec.s_end if sec.s_end > 0 else length)
        times = {}
        for name, lap in laps.items():
            at = lap.time_at(np.array([start, end, length]))
            # a section over the line: from its start to the line, then from the line on
            times[name] = float(at[1] - at[0]) if end > start else float(at[2] - at[0] + at[1])
        rows.append({"section": sec.name, "kind": sec.kind, "start_m": round(start, 1), "end_m": round(end, 1),
                     **{f"{name}_s": round(v, 3) for name, v in times.items()},
                     "delta_teacher_s": round(times["driver"] - times["teacher"], 3),
                     "delta_reference_s": round(times["driver"] - times["reference"], 3)})
    return pd.DataFrame(rows)


def gains_and_losses(table: pd.DataFrame, k: int = 3) -> dict[str, list[dict]]:
    """The ``k`` sections where the driver gains most on the teacher, and the ``k`` where it loses."""
    order = table.sort_values("delta_teacher_s")
    pick = lambda rows: [{"section": str(r.section), "delta_teacher_s": float(r.delta_teacher_s)} for r in rows.itertuples()]  # noqa: E731
    return {"gains": pick(order[order.delta_teacher_s < 0].head(k)),
            "losses": pick(order[order.delta_teacher_s > 0].iloc[::-1].head(k))}


def checkpoint_of(target: str) -> Path:
    """A checkpoint file or folder as given, or a run folder's best clean policy, else its latest."""
    path = Path(target)
    for candidate in (path, path / "checkpoints" / "best", path / "checkpoints" / "latest"):
        if (candidate / "checkpoint.pt").is_file() or (candidate.is_file() and candidate.suffix == ".pt"):
            return candidate
    raise CheckpointError(f"{target}: no checkpoint there (a checkpoint file or folder, or a run folder)")


@dataclass
class CheckpointLaps:
    """A checkpoint's deployed driver on one flying lap (:func:`checkpoint_laps`)."""

    track: Track
    car: CarParams
    kind: str  # "hybrid" (a proposal or residual run's deployed driver) or "actor"
    laps: dict[str, LapTrace]


def checkpoint_laps(path: str, track: Track | None = None, actor_only: bool = False, seed: int = 0) -> CheckpointLaps:
    """The flying laps of a checkpoint's deployed driver, the teacher (at the pace the run
    trained with on its own track, else the AI's fastest clean pace) and the reference, on
    ``track`` (None: the one the checkpoint trained on) with the checkpoint's car."""
    from sophy.agent.qr_sac import load_checkpoint
    from sophy.scenarios.hybrid import HybridDriver
    from sophy.race import load_racer
    from sophy.sim.car import get_car
    from sophy.sim.track_io import get_track

    extra = load_checkpoint(path).get("extra", {})
    track = track or get_track(extra.get("track") or "maggiore")
    car = get_car(extra.get("car") or track.default_car)
    driver, features = load_racer(str(path), actor_only=actor_only)
    same_track = extra.get("track") in (None, track.name)
    laps = compare_laps(track, car, driver, features, extra.get("teacher_pace") if same_track else None, seed)
    kind = "hybrid" if isinstance(driver, HybridDriver) and not actor_only else "actor"
    return CheckpointLaps(track, car, kind, laps)
