"""Multi-table stratified sampling (docs/paper.md §6): a fixed count from each table per batch.

The counts come from the configured shares by largest-remainder rounding, so they always sum to
the batch size and each table's count is its exact quota rounded up or down.

While a table is *short* (it holds fewer rows than ``min_table_rows``, e.g. a scenario whose
first task has not finished yet), its share is handed to the tables that are ready, in
proportion to their shares, by the same rounding. As soon as it is ready it gets its own count
again. This keeps every batch full from the start without drawing from an empty table; the
per-batch counts are exposed (``last_counts``) and logged, so the redistribution is visible.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from sophy.core.batch import TransitionBatch
from sophy.replay.table import ReplayTable


def largest_remainder(total: int, shares: Sequence[float]) -> np.ndarray:
    """Integer counts summing to ``total``, proportional to ``shares`` (Hamilton's method).

    Ties in the remainders go to the earlier entry, so the result is deterministic.
    """
    w = np.asarray(shares, dtype=np.float64)
    if w.ndim != 1 or w.size == 0 or np.any(w < 0) or not np.isfinite(w).all() or w.sum() <= 0:
        raise ValueError(f"shares must be non-negative with a positive sum, got {list(shares)}")
    quota = total * w / w.sum()
    counts = np.floor(quota).astype(np.int64)
    left = int(total - counts.sum())
    order = np.lexsort((np.arange(w.size), -(quota - counts)))  # largest remainder first
    counts[order[:left]] += 1
    return counts


class StratifiedSampler:
    def __init__(
        self,
        tables: Mapping[str, ReplayTable],
        shares: Mapping[str, float],
        batch_size: int,
        seed: int = 0,
        min_table_rows: int = 1,
    ):
        missing = sorted(set(tables) - set(shares))
        extra = sorted(set(shares) - set(tables))
        if missing or extra:
            raise ValueError(f"replay shares and tables differ: missing {missing}, unknown {extra}")
        self.tables = dict(tables)
        self.names = list(self.tables)
        self.set_shares(shares)
        self.batch_size = int(batch_size)
        self.min_table_rows = max(1, int(min_table_rows))
        self.rng = np.random.default_rng(seed)
        self.last_counts: dict[str, int] = {}

    def set_shares(self, shares: Mapping[str, float]) -> None:
        """Each table's share of every batch from now on; the tables stay the same."""
        if set(shares) != set(self.tables):
            raise ValueError(f"replay shares {sorted(shares)} do not match the tables {sorted(self.tables)}")
        values = np.array([float(shares[n]) for n in self.names])
        largest_remainder(1, values)  # validates the shares
        self.shares = values

    def counts(self) -> np.ndarray:
        """Rows per table for the next batch (short tables get 0, their share moves on)."""
        ready = np.array([len(self.tables[n]) >= self.min_table_rows for n in self.names])
        weights = np.where(ready, self.shares, 0.0)
        if weights.sum() <= 0 and ready.any():
            # every table with a share is short (the only data so far is in a table whose share
            # has decayed to 0): sample the ready tables by their rows rather than stop
            weights = np.array([len(self.tables[n]) if r else 0 for n, r in zip(self.names, ready)], float)
        if weights.sum() <= 0:
            raise ValueError("no replay table with a positive share is ready to sample")
        return largest_remainder(self.batch_size, weights)

    def sample(self) -> TransitionBatch:
        counts = self.counts()
        parts, tags = [], []
        for i, (name, count) in enumerate(zip(self.names, counts)):
            if count:
                parts.append(self.tables[name].sample(int(count), self.rng))
                tags.append(np.full(count, i, np.int16))
        self.last_counts = {n: int(c) for n, c in zip(self.names, counts)}
        return TransitionBatch.concat(parts, table=np.concatenate(tags))
