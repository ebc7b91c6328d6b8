"""The stewards: time penalties and warnings in every race of selection, the round robin,
``sophy race`` and the benches.

In GT Sophy's races a driver paid a penalty "for either exceeding the course bounds or colliding
with another driver" (the paper, Fig. 3). The stewards here judge two kinds of incident, in the
spirit of Gran Turismo's penalty system:

- **An at-fault collision**: a collision that :class:`~sophy.env.race_stats.RaceStats` counts
  as the car's fault (the unsporting rule, judged as the contact starts). Its weight is the
  closing speed of the two cars in the step before they touched (the relative velocity along
  the line between their centres): below ``warn_below_mps`` a warning; from ``heavy_mps`` the
  heavy penalty ``heavy_penalty_s``; in between ``collision_penalty_s``. The car that was hit
  is judged on its own fault, so a victim gets nothing. The rule and its closing speed are
  :class:`~sophy.env.race_stats.FoulPrice` and ``RaceStats``'s, which the reward's ``foul``
  component charges in training too.
- **An excursion** (three tyres out, the simulator's off-course flag) **with a gain**: the car
  covered the stretch of track from where it was ``LEAD_S`` before it left (a cut starts with
  the braking it saves) to where it came back in less time than it would have taken on the
  tarmac, by more than ``cut_tolerance_s``. The time on the tarmac is
  the reference limit lap's over that stretch (:mod:`sophy.sim.reference`) times the car's own
  pace over the ``PACE_WINDOW_S`` before it left (its time over the reference's there), held
  to [1, ``PACE_CAP``]. The penalty is ``max(cut_penalty_s, cut_gain_factor * gain)``. An
  excursion without a gain is a warning (track limits). An excursion that starts within
  ``victim_window_s`` of a contact the car did not cause is excused: it was pushed off.

The reference lap is the car's physical limit on the tarmac, so a gain over it off the tarmac
comes from the shortcut, and a car that only runs wide loses time against it and is warned. The
pace factor lets a car slower than the limit be judged against its own speed, and its cap keeps
a car that crawled into a corner from being judged against a crawl.

**Penalties are served as added race time, not as a slow-down on track.** A car slowed for a
few seconds in traffic is a hazard to the cars behind it, and the policies never saw a power cut
in training (their observations hold no penalty state), so a slow-down would judge their
reaction to a situation they cannot sense. Added time is exact, cannot cause the next incident,
and leaves the race on the road as it was driven. A finisher's result is its race time plus its
penalties; a car that did not finish gives up its penalty as distance at its own mean speed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from sophy.core.errors import SophyInputError
from sophy.env.race_stats import COLLISION, HEAVY_COLLISION, LIGHT_CONTACT, FoulPrice, RaceStats
from sophy.sim.reference import ReferenceLap
from sophy.sim.track import Track
from sophy.sim.world import STEP_DT, World

#: Incident kinds in the stewards' log.
LEAD_S = 2.0
PACE_WINDOW_S = 5.0
PACE_CAP = 1.1

CUT, TRACK_LIMITS, PUSHED_OFF = "cut", "track_limits", "pushed_off"
__all__ = ["COLLISION", "HEAVY_COLLISION", "LIGHT_CONTACT", "CUT", "TRACK_LIMITS", "PUSHED_OFF",
           "Stewards", "StewardsConfig", "adjusted_standings", "reference_clock"]


@dataclass
class StewardsConfig:
    """The stewards' scale (``select.stewards``). ``enabled: false`` judges nothing."""

    enabled: bool = True
    collision_penalty_s: float = 2.0
    heavy_penalty_s: float = 5.0
    heavy_mps: float = 4.0  # closing speed from which an at-fault collision is heavy
    warn_below_mps: float = 1.0  # closing speed under which an at-fault collision is a warning
    cut_penalty_s: float = 1.0  # the least penalty for an excursion that gained time...
    cut_gain_factor: float = 2.0  # ...else this many times the time gained
    cut_tolerance_s: float = 0.1  # a gain up to this is no gain
    victim_window_s: float = 2.0  # an excursion this soon after a contact the car did not cause is excused

    def __post_init__(self) -> None:
        values = [self.collision_penalty_s, self.heavy_penalty_s, self.heavy_mps, self.warn_below_mps,
                  self.cut_penalty_s, self.cut_gain_factor, self.cut_tolerance_s, self.victim_window_s]
        if min(values) < 0 or self.heavy_mps < self.warn_below_mps:
            raise SophyInputError("select.stewards: every value must be >= 0 and heavy_mps >= warn_below_mps")

    @property
    def price(self) -> FoulPrice:
        """The collision part of this scale."""
        return FoulPrice(self.warn_below_mps, self.heavy_mps, self.collision_penalty_s, self.heavy_penalty_s)


def reference_clock(track: Track, ref: ReferenceLap):
    """``clock(distance_m)``: the reference lap's elapsed time at an unwrapped centre-line
    distance (s), laps included, so ``clock(d1) - clock(d0)`` is its time from d0 to d1."""
    at_point = np.concatenate([[0.0], np.cumsum(ref.point_times())])
    s_point = np.append(track.s, track.length_m)
    lap = float(at_point[-1])

    def clock(distance_m: np.ndarray) -> np.ndarray:
        laps, rest = np.divmod(np.asarray(distance_m, float), track.length_m)
        return laps * lap + np.interp(rest, s_point, at_point)

    return clock


class Stewards:
    """Judges the incidents of every car of a one-world race, one :meth:`update` per step, after
    ``stats.update()``. Per car: ``penalties`` (count), ``penalty_s`` and ``warnings``; every
    decision is a row of :meth:`log`."""

    def __init__(self, world: World, stats: RaceStats, ref: ReferenceLap, cfg: StewardsConfig | None = None,
                 names: list[str] | None = None):
        if world.n_worlds != 1:
            raise ValueError("the stewards judge one race (one world)")
        self.world, self.stats, self.cfg = world, stats, cfg or StewardsConfig()
        self.clock = reference_clock(world.track, ref)
        n = world.n
        self.names = names or [str(k + 1) for k in range(n)]
        self.penalties = np.zeros(n, np.int64)
        self.penalty_s = np.zeros(n)
        self.warnings = np.zeros(n, np.int64)
        self.out = np.zeros(n, bool)  # in an excursion
        self.out_step = np.zeros(n, np.int64)
        self.out_from_m = np.zeros(n)
        self.out_excused = np.zeros(n, bool)
        self.out_pace = np.ones(n)
        self.out_lead = np.zeros(n, np.int64)
        self.lead = max(1, int(round(LEAD_S / STEP_DT)))
        self.pace_window = max(self.lead + 2, int(round(PACE_WINDOW_S / STEP_DT)))
        self.ring = np.tile(world.distance_m, (self.pace_window, 1))  # distance after step t at t % window
        self.victim_window = max(1, int(round(self.cfg.victim_window_s / STEP_DT)))
        self.events: list[dict] = []
        self._remember()

    def _remember(self) -> None:
        """Every car's distance: the step before."""
        self.prev_distance = self.world.distance_m.copy()

    def update(self) -> None:
        t = self.stats.t - 1  # the step RaceStats has just counted
        if self.cfg.enabled:
            self._collisions(t)
            self._excursions(t)
        self._remember()
        self.ring[t % self.pace_window] = self.world.distance_m

    def finish(self) -> None:
        """Judge the excursions still open when the race ends."""
        if self.cfg.enabled:
            for k in np.flatnonzero(self.out):
                self._judge_excursion(int(k), self.stats.t - 1, float(self.world.distance_m[k]))
            self.out[:] = False

    # ------------------------------------------------------------------ collisions
    def _collisions(self, t: int) -> None:
        st, price = self.stats, self.cfg.price
        for i in np.flatnonzero(st.last_new_fault):
            v = float(st.onset_closing[i])
            kind, pen = price.verdict(v)
            other = int(st.onset_other[i])
            self._decide(int(i), t, kind, pen, closing_mps=v,
                         other=self.names[other] if other >= 0 else "")

    # ------------------------------------------------------------------ excursions
    def _excursions(self, t: int) -> None:
        w, st = self.world, self.stats
        off = w.off_course & w.active
        for k in np.flatnonzero(off & ~self.out):
            self.out[k] = True
            self.out_step[k] = t
            lead = min(t, self.lead)
            self.out_lead[k] = lead
            self.out_from_m[k] = self.ring[(t - 1 - lead) % self.pace_window, k]  # after step t - 1 - lead
            self.out_pace[k] = self.pace(int(k), t)
            pushed = (t - st.last_contact[k] <= self.victim_window) & ~st.episode_fault[k]
            self.out_excused[k] = bool(pushed)
        for k in np.flatnonzero(self.out & ~off):  # back on the tarmac in step t: out until step t - 1
            self._judge_excursion(int(k), t - 1, float(self.prev_distance[k]))
            self.out[k] = False

    def pace(self, k: int, t: int) -> float:
        """Car k's time over the reference's, from ``PACE_WINDOW_S`` before step t to the step
        before it, held to [1, PACE_CAP]."""
        steps = min(t, self.pace_window - 1)  # the ring holds the distances after steps t - window .. t - 1
        back = self.ring[t % self.pace_window, k]  # the oldest (the start distance while t < window)
        ref = float(self.clock(self.prev_distance[k]) - self.clock(back))
        if steps == 0:
            return 1.0
        return float(np.clip(steps * STEP_DT / ref, 1.0, PACE_CAP)) if ref > 0 else PACE_CAP

    def excursion_gain_s(self, k: int, last_step: int, to_m: float) -> tuple[float, float]:
        """The time car k gained in its excursion over the same stretch on the tarmac at its own
        pace (s), lead-in included, and how long it was out. The stretch ends at ``to_m``, where
        it was after its last step out (``last_step``)."""
        out = last_step - self.out_step[k] + 1
        took = (out + self.out_lead[k]) * STEP_DT
        ref = float(self.clock(to_m) - self.clock(self.out_from_m[k]))
        return ref * self.out_pace[k] - took, out * STEP_DT

    def _judge_excursion(self, k: int, last_step: int, to_m: float) -> None:
        gain, took = self.excursion_gain_s(k, last_step, to_m)
        cfg = self.cfg
        if self.out_excused[k]:
            self._decide(k, last_step, PUSHED_OFF, 0.0, warn=False, gain_s=gain, out_s=took)
        elif gain > cfg.cut_tolerance_s:
            self._decide(k, last_step, CUT, max(cfg.cut_penalty_s, cfg.cut_gain_factor * gain), gain_s=gain, out_s=took)
        else:
            self._decide(k, last_step, TRACK_LIMITS, 0.0, gain_s=gain, out_s=took)

    # ------------------------------------------------------------------ decisions
    def _decide(self, k: int, t: int, kind: str, penalty_s: float, warn: bool = True, **detail) -> None:
        """A penalty (``penalty_s > 0``), else a warning, or with ``warn=False`` no action."""
        if penalty_s > 0:
            self.penalties[k] += 1
            self.penalty_s[k] += penalty_s
            decision = f"+{penalty_s:.1f} s"
        elif warn:
            self.warnings[k] += 1
            decision = "warning"
        else:
            decision = "no action"
        self.events.append({"time_s": round((t + 1) * STEP_DT, 1), "car": self.names[k], "incident": kind,
                            "decision": decision,
                            "penalty_s": penalty_s, **detail})

    def log(self) -> pd.DataFrame:
        """Every decision in order: time, car, incident, decision, and its figures."""
        cols = ["time_s", "car", "incident", "decision", "penalty_s", "closing_mps", "other", "gain_s", "out_s"]
        return pd.DataFrame(self.events, columns=cols)


def adjusted_standings(distance_m: np.ndarray, covered_m: np.ndarray, finish_time_s: np.ndarray,
                       penalty_s: np.ndarray, elapsed_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Places after penalties (1 = winner) and each finisher's total time. Finishers rank by race
    time plus penalties; the rest by distance (``distance_m``, where each is on the track) less
    their penalty driven at their mean speed (``covered_m`` in ``elapsed_s``)."""
    finished = np.isfinite(finish_time_s)
    total = np.where(finished, finish_time_s + penalty_s, np.nan)
    mean_speed = np.maximum(covered_m, 0.0) / max(elapsed_s, STEP_DT)
    key = np.where(finished, total, 1e12 - (distance_m - penalty_s * mean_speed))
    place = np.empty(len(key), np.int64)
    place[np.argsort(key, kind="stable")] = np.arange(1, len(key) + 1)
    return place, total
