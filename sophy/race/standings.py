"""A race's order: the places, and each car's time behind the leader.

:func:`standings` ranks one race (finishers by finish time, then the rest by distance).
:class:`LeaderClock` gives each car's gap to the leader as a timing screen does: the time since
the first car passed the distance the car is at now. It is smooth through the race (a gap moves
only as fast as the two cars' times over the same stretch differ), needs no speed (so a car
braking for a corner, or a leader parked at the flag, does not spike it), and holds each car's
last gap once it has finished or retired.
"""

from __future__ import annotations

import numpy as np


def standings(distance_m: np.ndarray, finish_time_s: np.ndarray) -> np.ndarray:
    """Places (1 = winner) of one race: finishers by finish time, then the rest by distance."""
    finished = np.isfinite(finish_time_s)
    key = np.where(finished, finish_time_s, 1e12 - distance_m)
    place = np.empty(len(key), np.int64)
    place[np.argsort(key, kind="stable")] = np.arange(1, len(key) + 1)
    return place


class LeaderClock:
    """The gap of every car of one race to its leader, step by step.

    The clock keeps the leading distance (the furthest any racing car has driven) against the race
    time, so it knows when the road's front first reached each distance. A car's gap at time ``t``
    and distance ``d`` is ``t`` less that time, interpolated between steps; a car behind where the
    leader started is as many seconds behind as the race is old. ``max_steps`` bounds the race.
    """

    def __init__(self, start_distance_m: np.ndarray, max_steps: int):
        self.lead_m = np.empty(max_steps + 1)
        self.time_s = np.empty(max_steps + 1)
        self.lead_m[0], self.time_s[0], self.n = float(np.max(start_distance_m)), 0.0, 1
        self.gap_s = np.zeros(len(start_distance_m))

    def update(self, time_s: float, distance_m: np.ndarray, racing: np.ndarray) -> np.ndarray:
        """The gaps at ``time_s`` with every car at ``distance_m``; only the ``racing`` cars move the
        leading distance and their own gap (the rest keep theirs). Returns a copy."""
        front = float(distance_m[racing].max()) if racing.any() else -np.inf
        k = self.n
        self.lead_m[k], self.time_s[k] = max(self.lead_m[k - 1], front), time_s
        self.n += 1
        lead, clock = self.lead_m[:self.n], self.time_s[:self.n]
        d = distance_m[racing]
        i = np.searchsorted(lead, d, side="left")  # the first step at which the front was at d or beyond
        first = i == 0
        i = np.maximum(i, 1)
        span = lead[i] - lead[i - 1]  # > 0: lead[i - 1] < d <= lead[i]
        frac = np.where(span > 0, (d - lead[i - 1]) / np.where(span > 0, span, 1.0), 1.0)
        passed_at = np.where(first, clock[0], clock[i - 1] + frac * (clock[i] - clock[i - 1]))
        self.gap_s[racing] = time_s - passed_at
        return self.gap_s.copy()
