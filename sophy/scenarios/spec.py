"""Scenario specs: what a training task launches, where, against whom, and for how long.

A scenario (docs/paper.md §6) has a name, which is also its replay table, and a share: its part of
the task assignments and of every replay batch. It launches *groups*: one agent car with
``opponents`` opponents (1v0, 1v1, 1v2, 1v3, 1v7), or a standing grid (``grid: true``). Several
groups share one 20-car world, spread evenly around the lap (or all before one section).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from sophy.core.errors import SophyInputError

OPPONENT_KINDS = ("population", "ai", "pid")
#: Where a group's agents start: anywhere in it, at its back (behind every opponent: they have to
#: pass), or abreast of its one opponent (a group of two, side by side).
FORMATIONS = ("random", "behind", "abreast")
#: What a scenario may name instead of a section, resolved on each track by :meth:`ScenarioMix.for_track`:
#: its longest straight, its slowest curve (lowest reference speed; a chicane only if it has no
#: curve) and its tightest chicane (highest curvature).
SECTION_PICKS = ("@longest_straight", "@slowest_curve", "@tightest_chicane")


@dataclass
class ScenarioSpec:
    name: str
    share: float = 1.0
    #: Opponents per group: 0 (1v0), 1, 2, 3 or 7; a grid start has ``agents + opponents`` cars.
    opponents: int = 0
    #: Agent cars per group (default 1): with more, the learning policy races copies of itself,
    #: as a team does (team races count collisions between team-mates too).
    agents: int = 1
    #: Groups in one world; 0 fits as many as the world's cars allow.
    groups_per_world: int = 0
    #: A standing grid start: the staggered grid of races, ``grid_spacing_m`` between rows, speed 0.
    grid: bool = False
    grid_spacing_m: float = 8.0
    #: Launch around this section instead of anywhere on the lap.
    section: str | None = None
    #: With a section: the agent starts this far before the section start.
    launch_before_m: float = 150.0
    #: Start speed as a fraction of the reference-lap speed at the launch point.
    speed_frac: list[float] = field(default_factory=lambda: [0.5, 0.9])
    #: Distance between consecutive cars of a group along the track (m).
    spacing_m: list[float] = field(default_factory=lambda: [8.0, 30.0])
    #: Lateral jitter around the racing line (m).
    lateral_m: float = 2.0
    #: The task's limits: time, and (if set) the agent's distance driven.
    time_limit_s: float = 150.0
    distance_limit_m: float | None = None
    #: Who drives the opponents: the opponent population, the built-in AI, or a PID on a line.
    opponent_kind: str = "population"
    #: PID opponents hold one of these lateral offsets (m, + left), at this share of the reference speed.
    pid_offsets_m: list[float] = field(default_factory=lambda: [0.0])
    pid_speed_frac: float = 0.85
    #: Where the agents start in their group (:data:`FORMATIONS`).
    formation: str = "random"
    #: The built-in AI opponents' pace range [lo, hi] in this scenario (default: the trainer's
    #: ``ai_pace``): a range below the agent's own pace launches it behind slower cars.
    ai_pace: list[float] | None = None

    def __post_init__(self) -> None:
        where = f"scenario {self.name!r}"
        if self.share < 0:
            raise SophyInputError(f"{where}: share must be >= 0")
        if not 0 <= self.opponents <= 19:
            raise SophyInputError(f"{where}: opponents must be in 0..19")
        if not 1 <= self.agents <= 20 or self.agents + self.opponents > 20:
            raise SophyInputError(f"{where}: agents must be >= 1 and agents + opponents <= 20")
        if self.opponent_kind not in OPPONENT_KINDS:
            raise SophyInputError(f"{where}: opponent_kind must be one of {', '.join(OPPONENT_KINDS)}")
        for key in ("speed_frac", "spacing_m"):
            v = getattr(self, key)
            if len(v) != 2 or v[0] > v[1] or v[0] < 0:
                raise SophyInputError(f"{where}: {key} must be [lo, hi] with 0 <= lo <= hi")
        if self.time_limit_s <= 0:
            raise SophyInputError(f"{where}: time_limit_s must be > 0")
        if self.formation not in FORMATIONS:
            raise SophyInputError(f"{where}: formation must be one of {', '.join(FORMATIONS)}")
        if self.formation == "abreast" and (self.group_size != 2 or self.grid):
            raise SophyInputError(f"{where}: an abreast launch is one agent beside one opponent, not a grid")
        if self.ai_pace is not None and (len(self.ai_pace) != 2 or not 0.1 <= self.ai_pace[0] <= self.ai_pace[1] <= 1.05):
            raise SophyInputError(f"{where}: ai_pace must be [lo, hi] with 0.1 <= lo <= hi <= 1.05")

    @property
    def group_size(self) -> int:
        return self.agents + self.opponents

    def groups_in(self, n_cars: int) -> int:
        fit = n_cars // self.group_size
        if fit < 1:
            raise SophyInputError(f"scenario {self.name!r}: a group of {self.group_size} cars does not fit a {n_cars}-car world")
        return fit if self.groups_per_world <= 0 else min(fit, self.groups_per_world)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> "ScenarioSpec":
        from sophy.core.config import from_mapping

        if "name" not in values:
            raise SophyInputError("every scenario needs a name")
        return from_mapping(cls, values, f"scenario {values['name']!r}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class ScenarioMix:
    name: str
    scenarios: list[ScenarioSpec]

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> "ScenarioMix":
        unknown = sorted(set(values) - {"name", "scenarios"})
        if unknown:
            raise SophyInputError(f"scenarios: unknown key(s) {', '.join(unknown)}")
        items = values.get("scenarios") or []
        if not items:
            raise SophyInputError("scenarios: the mix lists no scenario")
        specs = [ScenarioSpec.from_dict(dict(v)) for v in items]
        names = [s.name for s in specs]
        if len(set(names)) != len(names):
            raise SophyInputError(f"scenarios: duplicate names in {names}")
        if sum(s.share for s in specs) <= 0:
            raise SophyInputError("scenarios: the shares must have a positive sum")
        return cls(str(values.get("name", "mix")), specs)

    @property
    def shares(self) -> dict[str, float]:
        return {s.name: s.share for s in self.scenarios}

    def get(self, name: str) -> ScenarioSpec:
        for s in self.scenarios:
            if s.name == name:
                return s
        raise KeyError(name)

    def for_track(self, track: Any, speed: Any) -> "ScenarioMix":
        """This mix with its section picks (:data:`SECTION_PICKS`) resolved on ``track``, given the
        reference speed at each track point. A pick the track has nothing for (a track without a
        chicane) drops its scenario; the other shares keep their proportions."""
        import dataclasses

        specs = []
        for spec in self.scenarios:
            if spec.section is None or not spec.section.startswith("@"):
                specs.append(spec)
                continue
            if spec.section not in SECTION_PICKS:
                raise SophyInputError(f"scenario {spec.name!r}: unknown section pick {spec.section!r}; "
                                      f"picks are {', '.join(SECTION_PICKS)}")
            name = pick_section(track, speed, spec.section)
            if name is not None:
                specs.append(dataclasses.replace(spec, section=name))
        if not specs or sum(s.share for s in specs) <= 0:
            raise SophyInputError(f"scenarios: nothing of the mix {self.name!r} fits track {track.name!r}")
        return ScenarioMix(self.name, specs)

    def check_sections(self, section_names: list[str]) -> None:
        for s in self.scenarios:
            if s.section is not None and s.section not in section_names:
                raise SophyInputError(f"scenario {s.name!r}: the track has no section {s.section!r}; it has {', '.join(section_names)}")


def pick_section(track: Any, speed: Any, pick: str) -> str | None:
    """The name of the section ``pick`` stands for on ``track`` (None if it has none)."""
    import numpy as np

    secs = list(enumerate(track.sections))
    if pick == "@longest_straight":
        pool = [(int(np.sum(track.section_id == i)), sec.name) for i, sec in secs if sec.kind == "straight"]
        return max(pool)[1] if pool else None
    if pick == "@slowest_curve":
        for kinds in (("curve",), ("curve", "chicane")):  # a chicane only if there is no curve
            pool = [(float(speed[track.section_id == i].min()), sec.name) for i, sec in secs
                    if sec.kind in kinds and np.any(track.section_id == i)]
            if pool:
                return min(pool)[1]
        return None
    pool = [(float(np.abs(track.curvature[track.section_id == i]).max()), sec.name) for i, sec in secs
            if sec.kind == "chicane" and np.any(track.section_id == i)]
    return max(pool)[1] if pool else None
