"""The teacher: the built-in AI at its fastest clean pace for a track and car.

With ``algo.teacher_weight > 0`` the rollout workers ask a noiseless :class:`BuiltinAI` what it
would do in the state of every learning car, every step, and store that as the transition's
``teacher_action`` (DAgger, Ross et al. 2011): the student is taught on its own states, its
recoveries included, which a table of the AI's own laps cannot show. The AI reacts to traffic
(it brakes for a slower car, pulls out on a straight, never steers into a car alongside), so
its labels in race scenarios carry those manners too.

Its pace is the fastest of :data:`PACES` at which four AI cars, with the AI's usual skill noise
(pace and line), lap the track cleanly twice from a standing grid
(:func:`sophy.scenarios.ai_check.check_ai_laps`); the teacher itself drives without noise. The
noise buys a margin: a pace that is clean only when driven exactly leaves a student that imitates
it a little off nothing to spare (at Maggiore's noiseless limit, pace 1.00, students grazed the
edge once a lap). Cached on disk beside the reference lap (``runs/cache/teacher/``).
"""

from __future__ import annotations

import dataclasses
import json

from sophy.core.paths import runs_dir, write_cache_text
from sophy.scenarios.ai_check import check_ai_laps
from sophy.sim.car import CarParams
from sophy.sim.ai import BuiltinAI
from sophy.sim.ai.limits import PACES
from sophy.sim.reference import ReferenceLap, cache_key
from sophy.sim.track import Track
from sophy.sim.world import World

_VERSION = 4  # part of the cache entry: a change to the check or the AI rebuilds it


@dataclasses.dataclass(frozen=True)
class TeacherPace:
    track: str
    car: str
    pace: float  # fraction of the reference speed profile
    lap_s: float  # the teacher's best clean lap at that pace (nan if no pace was clean)
    reference_lap_s: float

    @property
    def ratio(self) -> float:
        """The teacher's clean lap over the reference lap: the bar a learned driver must beat."""
        return self.lap_s / self.reference_lap_s


def fastest_clean_pace(track: Track, car: CarParams, use_disk: bool = True) -> TeacherPace:
    """The teacher's pace for ``(track, car)``: the fastest of :data:`PACES` that laps cleanly
    with skill noise (the slowest tried if none does, with ``lap_s`` nan); ``lap_s`` is the best
    clean lap of that check."""
    path = runs_dir() / "cache" / "teacher" / f"{cache_key(track, car)}.json"
    if use_disk and path.is_file():
        try:
            entry = json.loads(path.read_text())
            if entry.pop("version") == _VERSION:
                return TeacherPace(**entry)
        except (OSError, ValueError, KeyError, TypeError):
            pass  # a stale or corrupt entry is rebuilt
    found = None
    for pace in PACES:
        check = check_ai_laps(track, car, pace=pace)  # the AI's default skill noise
        if check.ok:
            found = TeacherPace(track.name, car.name, pace, check.best_lap_s, check.reference_lap_s)
            break
    if found is None:
        found = TeacherPace(track.name, car.name, PACES[-1], float("nan"), check.reference_lap_s)
    if use_disk:
        write_cache_text(path, json.dumps({"version": _VERSION, **dataclasses.asdict(found)}))
    return found


def make_teacher(world: World, ref: ReferenceLap, pace: float | None = None) -> BuiltinAI:
    """The teacher over every car of ``world``: the AI without skill noise, at ``pace`` (None:
    :func:`fastest_clean_pace`). Its :meth:`~BuiltinAI.actions` are the labels; it drives nothing."""
    if pace is None:
        pace = fastest_clean_pace(world.track, world.car).pace
    return BuiltinAI(world, pace=pace, skill_std=0.0, line_std_m=0.0, ref=ref)
