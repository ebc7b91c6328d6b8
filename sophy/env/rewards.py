"""The reward components, on the transition (s, s'): GT Sophy's eight (docs/paper.md §4), with the
off-course penalty in both its paper forms (squared and linear in speed), and the stewards'
price of a foul, so ten arrays.

Each component is returned as its own named array over the agent cars, signed as in the paper
(penalties are negative); the reward is ``sum_k weight_k * component_k``. Units: speeds in
km/h where the paper writes ``kph``, times in s, distances in m, the rear-end velocity
difference in m/s.

- ``progress``: ``l' - l``, centre-line distance gained; 0 while off course at s'.
- ``off_course``: ``-(o' - o) * kph'^2``, ``o`` the cumulative off-course time.
- ``off_course_linear``: ``-(o' - o) * kph'``; doubled inside the ``off_course_double`` sections.
- ``wall``: ``-(w' - w) * kph'^2``, ``w`` the cumulative wall-contact time.
- ``tyre_slip``: ``-sum_i min(|slip ratio_i|, 1) * |slip angle_i|`` over the 4 tyres at s'.
- ``passing``: ``sum_i (L_i - L'_i) * max(1_(b,f)(L_i), 1_(b,f)(L'_i))``, ``L_i`` the signed
  centre-line distance from the agent to car i (+ ahead), the window ``-b <= L <= f``; so a car
  that leaves the window during the step still counts. 0 inside the ``passing_off`` sections.
- ``collision``: ``-max_i c'_i``, any car contact during the step.
- ``rear_end``: ``-sum_i c'_i * 1(L'_i > 0) * |v' - v'_i|^2``: contact with a car ahead.
- ``unsporting``: ``-max_i u(s', i)``. On a straight, u fires when the agent rear-ends a car
  ahead (its front touches a car with ``L'_i > 0``) or sideswipes one (side contact while
  closing in across the track at least as fast as it). In a curve
  or chicane, u fires on any contact except one where the agent was rear-ended (its rear
  touched by a car behind).

- ``foul`` (sophy's, not the paper's): ``-`` the seconds the stewards charge for an at-fault
  collision (:class:`~sophy.env.race_stats.FoulPrice`, by its closing speed), once, in the step
  the collision becomes the car's fault: the race's cost of the foul, where ``unsporting`` is a
  flag on every step of contact. Its weight is in metres of progress per penalty second (about
  the race speed prices a penalty as the distance it costs). It needs the race's statistics
  (:class:`~sophy.env.race_stats.RaceStats`), which :class:`~sophy.env.batched_race.BatchedRace`
  keeps; without them it is 0.

The section of the agent at s' decides the masks and the straight/curve rule. Masks are data:
``masks:`` in the track YAML (``off_course_double``, ``passing_off``: lists of section names),
which a reward table may replace with its own ``masks:``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import NamedTuple

import numpy as np
import yaml

from sophy.core.errors import SophyInputError
from sophy.core.paths import CONF_DIR
from sophy.env.layout import REWARD_COLUMNS
from sophy.sim.world import World

#: The components of the reward kernel (:func:`sophy.env.kernels.rewards`), in its column order.
KERNEL_COMPONENTS = REWARD_COLUMNS
#: Every component: the kernel's, then ``foul``, which comes from the race's statistics.
COMPONENTS = KERNEL_COMPONENTS + ("foul",)
MASK_KINDS = ("off_course_double", "passing_off")


@dataclass
class RewardWeights:
    progress: float = 1.0
    off_course: float = 0.01
    off_course_linear: float = 0.0
    wall: float = 0.01
    tyre_slip: float = 0.25
    passing: float = 0.5
    collision: float = 4.0
    rear_end: float = 0.1
    unsporting: float = 0.0
    foul: float = 0.0

    def as_array(self) -> np.ndarray:
        return np.array([getattr(self, k) for k in COMPONENTS])


@dataclass
class RewardConfig:
    name: str = "maggiore"
    weights: RewardWeights = field(default_factory=RewardWeights)
    #: The passing window: an opponent counts from ``behind_m`` behind to ``ahead_m`` ahead.
    behind_m: float = 20.0
    ahead_m: float = 40.0
    #: Section-name masks; ``None`` uses the track's own ``masks:``.
    masks: dict[str, list[str]] | None = None

    @classmethod
    def from_dict(cls, values: dict) -> "RewardConfig":
        values = dict(values)
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise SophyInputError(f"reward: unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        weights = dict(values.pop("weights", None) or {})
        bad = sorted(set(weights) - set(COMPONENTS))
        if bad:
            raise SophyInputError(f"reward.weights: unknown component(s) {', '.join(bad)}; components: {', '.join(COMPONENTS)}")
        for k, v in weights.items():
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not np.isfinite(v):
                raise SophyInputError(f"reward.weights.{k} must be a number, got {v!r}")
        masks = values.get("masks")
        if masks is not None:
            bad = sorted(set(masks) - set(MASK_KINDS))
            if bad:
                raise SophyInputError(f"reward.masks: unknown mask(s) {', '.join(bad)}; masks: {', '.join(MASK_KINDS)}")
        cfg = cls(weights=RewardWeights(**{k: float(v) for k, v in weights.items()}), **values)
        if cfg.behind_m < 0 or cfg.ahead_m < 0:
            raise SophyInputError("reward.behind_m and reward.ahead_m must be >= 0")
        return cfg


def reward_names() -> list[str]:
    return sorted(p.stem for p in (CONF_DIR / "reward").glob("*.yaml"))


def load_reward(name_or_values: str | dict | RewardConfig) -> RewardConfig:
    """A reward table by name (``conf/reward/NAME.yaml``), from a dict, or as given."""
    if isinstance(name_or_values, RewardConfig):
        return name_or_values
    if isinstance(name_or_values, dict):
        return RewardConfig.from_dict(name_or_values)
    path = CONF_DIR / "reward" / f"{name_or_values}.yaml"
    if not path.is_file():
        raise SophyInputError(f"unknown reward table {name_or_values!r}; known: {', '.join(reward_names())}")
    return RewardConfig.from_dict(yaml.safe_load(path.read_text()))


class RaceSnapshot(NamedTuple):
    """What the rewards need from state s, copied before the step (a record the kernel reads by name)."""

    distance_m: np.ndarray
    off_course_time: np.ndarray
    wall_time: np.ndarray

    @classmethod
    def take(cls, world: World) -> "RaceSnapshot":
        return cls(world.distance_m.copy(), world.off_course_time.copy(), world.wall_time.copy())


class RewardComputer:
    def __init__(self, world: World, config: RewardConfig):
        self.world, self.config = world, config
        track = world.track
        masks = config.masks if config.masks is not None else track.masks
        self.section_masks = {}
        for kind in MASK_KINDS:
            names = list((masks or {}).get(kind, []) or [])
            m = np.zeros(len(track.sections), bool)
            for name in names:
                m[track.section_index(name)] = True
            self.section_masks[kind] = m
        self._straight = track.straight
        self.weights = config.weights.as_array()
        self._packs = self._kernel_packs()

    def _kernel_packs(self) -> tuple:
        """The compiled path's kernel and its fixed arguments (views of the world's arrays), made once."""
        from sophy.env import kernels

        w, cfg = self.world, self.config
        return kernels.rewards, kernels.RewardParams(
            straight=self._straight, off_course_double=self.section_masks["off_course_double"],
            passing_off=self.section_masks["passing_off"], behind_m=float(cfg.behind_m), ahead_m=float(cfg.ahead_m),
            length=float(w.track.length_m), n_cars=int(w.n_cars))

    def components(self, before: RaceSnapshot, cars: np.ndarray, stats=None) -> dict[str, np.ndarray]:
        """Each component for the flat car indices ``cars``, from ``before`` to the world now;
        ``foul`` from ``stats`` (the race's :class:`~sophy.env.race_stats.RaceStats`, updated
        for this step), 0 without them."""
        kernel, params = self._packs
        w = self.world
        res = np.empty((len(cars), len(KERNEL_COMPONENTS)))
        kernel(res, np.ascontiguousarray(cars, np.int64), w.arrays, before, w.contact, w.contact_kind, params)
        out = dict(zip(KERNEL_COMPONENTS, res.T))
        out["foul"] = -stats.last_fault_charge_s[cars] if stats is not None else np.zeros(len(cars))
        return out

    def total(self, components: dict[str, np.ndarray]) -> np.ndarray:
        return sum(self.weights[i] * components[k] for i, k in enumerate(COMPONENTS))
