"""Does the built-in AI lap a track validly? Four cars from a standing, staggered grid, two laps.

The check behind ``sophy tracks show --ai`` and the track tests: every car must finish its laps
with each lap valid (no time with three tyres out) and never touch a wall. Its best lap over the
reference lap shows whether the AI's pace follows the track's ``ai_pace``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from sophy.scenarios.launch import staggered_grid
from sophy.sim.car import CarParams, get_car
from sophy.sim.ai import BuiltinAI
from sophy.sim.reference import reference_lap
from sophy.sim.track import Track
from sophy.sim.world import STEP_DT, World


@dataclasses.dataclass(frozen=True)
class AILapCheck:
    track: str
    car: str
    cars: int
    laps: int
    laps_completed: tuple[int, ...]  # per car
    invalid_laps: int
    wall_contact_s: float  # summed over the cars
    off_course_s: float  # summed over the cars
    best_lap_s: float  # best valid lap of any car (nan if none)
    reference_lap_s: float
    ai_pace: float

    @property
    def ok(self) -> bool:
        return (min(self.laps_completed) >= self.laps and self.invalid_laps == 0
                and self.wall_contact_s == 0.0 and self.off_course_s == 0.0)

    @property
    def pace_ratio(self) -> float:
        """Best AI lap over the reference lap (about 1 / ai_pace)."""
        return self.best_lap_s / self.reference_lap_s


def check_ai_laps(track: Track, car: CarParams | None = None, cars: int = 4, laps: int = 2,
                  seed: int = 1, pace: float | None = None, skill_std: float = 0.015,
                  line_std_m: float = 0.3, speed: np.ndarray | None = None) -> AILapCheck:
    """``pace`` (default: the track's ``ai_pace``), the skill noise and the limit profile
    ``speed`` (default: the AI's own) are :class:`BuiltinAI`'s."""
    car = car or get_car(track.default_car)
    ref = reference_lap(track, car)
    world = World(track, car, 1, cars)
    s, lateral = staggered_grid(track, cars, car_width_m=car.width_m)
    world.reset(np.ones((1, cars), bool), s=s[None], lateral=lateral[None], speed=0.0)
    ai = BuiltinAI(world, pace=pace, skill_std=skill_std, line_std_m=line_std_m, seed=seed, ref=ref, speed=speed)
    pace = ai.base_pace
    invalid = 0
    # The grid sits behind the line: the first crossing starts the clock, then `laps` more.
    for _ in range(int(((laps + 0.3) * ref.lap_time_s / pace + 30.0) / STEP_DT)):
        world.step(ai.actions())
        invalid += int((world.lap_completed & ~world.lap_valid).sum())
        if np.all(world.laps_completed >= laps):
            break
    best = world.best_lap_time
    return AILapCheck(
        track.name, car.name, cars, laps, tuple(int(k) for k in world.laps_completed), invalid,
        float(world.wall_time.sum()), float(world.off_course_time.sum()),
        float(np.nanmin(best)) if np.isfinite(best).any() else float("nan"),
        ref.lap_time_s, pace,
    )
