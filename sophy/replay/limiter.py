"""The sample-to-insert rate limiter and the minimum fill before training starts.

Counting in transitions: ``diff = (inserted - min_fill) * samples_per_insert - sampled``. Sampling a batch is
allowed once ``inserted >= min_fill`` and while ``diff >= batch`` - ``tolerance``: the learner may
run ahead of the ratio by at most ``tolerance`` sampled transitions. Inserting is allowed while
``diff <= tolerance``: the actors may run ahead by the same slack. ``samples_per_insert = 0``
disables the ratio and keeps only the minimum fill. The in-process runner uses these to choose
between collecting and updating; the Ray learner uses ``can_sample`` to wait for data.
"""

from __future__ import annotations


class RateLimiter:
    def __init__(self, samples_per_insert: float, min_fill: int, tolerance: float):
        if samples_per_insert < 0 or min_fill < 0 or tolerance < 0:
            raise ValueError("samples_per_insert, min_fill and tolerance must be >= 0")
        self.samples_per_insert = float(samples_per_insert)
        self.min_fill = int(min_fill)
        self.tolerance = float(tolerance)

    def diff(self, inserted: int, sampled: int) -> float:
        return (inserted - self.min_fill) * self.samples_per_insert - sampled

    def can_sample(self, inserted: int, sampled: int, batch: int) -> bool:
        if inserted < self.min_fill:
            return False
        if self.samples_per_insert == 0:
            return True
        return self.diff(inserted, sampled) - batch >= -self.tolerance

    def can_insert(self, inserted: int, sampled: int) -> bool:
        if inserted < self.min_fill or self.samples_per_insert == 0:
            return True
        return self.diff(inserted, sampled) <= self.tolerance
