"""``sophy select`` settings (``conf/select.yaml``, the ``select:`` node)."""

from __future__ import annotations

from dataclasses import dataclass, field

from sophy.core.errors import SophyInputError
from sophy.race import StewardsConfig

TEST_KINDS = ("time_trial", "grid_start", "slipstream_pass", "chicane_traffic", "defend")


@dataclass
class FilterConfig:
    opponents: int = 3  # built-in AI cars in the common eval race
    laps: int = 1
    seeds: list[int] = field(default_factory=lambda: [0, 1])
    #: Minimised over the filter races: the best clean lap, the time off course, the collisions
    #: the candidate caused and the stewards' penalties (being hit is not the candidate's doing).
    minimize: list[str] = field(default_factory=lambda: ["best_lap_s", "off_course_s", "at_fault_collisions", "penalties"])


@dataclass
class SkillTest:
    name: str
    kind: str
    section: str | None = None  # null: chosen from the track (longest straight, first chicane)
    weight: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in TEST_KINDS:
            raise SophyInputError(f"select.nathlon: test {self.name!r} has kind {self.kind!r}; kinds: {', '.join(TEST_KINDS)}")


@dataclass
class StarterConfig:
    checkpoint: str | None = None  # this policy drives the first switch_m metres of each race
    switch_m: float = 2100.0


@dataclass
class StartConfig:
    rolling: float = 0.0  # 0: a standing start; else the grid rolls off at this share of the reference speed
    retire_after_s: float = 20.0  # a car that gains under 10 m in this long retires (DNF)

    def __post_init__(self) -> None:
        if not 0.0 <= self.rolling <= 1.0 or self.retire_after_s <= 0:
            raise SophyInputError("select.start: rolling must be in [0, 1] and retire_after_s > 0")


@dataclass
class SelectConfig:
    #: Where candidates come from: null = every run of the track's MLflow experiment; else a
    #: list of MLflow run ids and/or checkpoint files or folders.
    sources: list[str] | None = None
    experiment: str | None = None
    max_per_run: int = 4  # the newest epoch checkpoints taken from each run
    filter: FilterConfig = field(default_factory=FilterConfig)
    nathlon: list[SkillTest] = field(default_factory=list)
    nathlon_seeds: list[int] = field(default_factory=lambda: [0, 1])
    include: list[str] = field(default_factory=list)  # the committee's step: always keep these...
    exclude: list[str] = field(default_factory=list)  # ...and never these
    top_k: int = 3
    round_robin: bool = False
    races_per_pair: int = 2
    team_size: int = 4
    laps: int = 1
    double_points: bool | None = None  # null: the track decides (Sarthe counts double)
    starter: StarterConfig = field(default_factory=StarterConfig)
    start: StartConfig = field(default_factory=StartConfig)
    stewards: StewardsConfig = field(default_factory=StewardsConfig)  # penalties and warnings in every race
    parallel: bool = False  # races on Ray workers instead of in-process
    register: bool = True  # registered model version per candidate, alias champion on the winner
    model_name: str | None = None  # null: sophy-<track>
    seed: int = 0

    def __post_init__(self) -> None:
        self.nathlon = [t if isinstance(t, SkillTest) else SkillTest(**t) for t in self.nathlon]
        if self.top_k < 1 or self.races_per_pair < 1 or not 1 <= self.team_size <= 10:
            raise SophyInputError("select: top_k and races_per_pair must be >= 1, team_size in 1..10")
        if self.laps < 1 or self.filter.laps < 1:
            raise SophyInputError("select: laps must be >= 1")
