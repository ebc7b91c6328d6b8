"""The learner's replay: one table per scenario and the stratified sampler, gated by a minimum fill.

The learner sees only :meth:`MultiTableReplay.batches`, an iterator of stratified
:class:`TransitionBatch`; the rollouts only :meth:`MultiTableReplay.add`.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass

import numpy as np

from sophy.core.batch import TransitionBatch
from sophy.core.errors import SophyInputError
from sophy.replay.sampler import StratifiedSampler
from sophy.replay.table import ReplayTable


@dataclass
class ReplayConfig:
    #: Transitions per table (paper: 10^7 in all, over 8-10 tables).
    capacity_per_table: int = 200_000
    #: If set, the total over all tables, split by the tables' shares (each at least 10,000).
    capacity_total: int | None = None
    #: ``float16`` halves the observation memory.
    obs_dtype: str = "float32"
    #: Transitions in all tables before the first update (paper preset: 40,000).
    min_fill: int = 2_000
    #: A table with fewer rows than this is short; its share moves to the ready tables.
    min_table_rows: int = 1
    seed: int = 0

    def __post_init__(self) -> None:
        if self.capacity_per_table < 1 or (self.capacity_total is not None and self.capacity_total < 1):
            raise SophyInputError("replay.capacity_per_table and replay.capacity_total must be >= 1")
        if self.obs_dtype not in ("float16", "float32"):
            raise SophyInputError(f"replay.obs_dtype must be float16 or float32, got {self.obs_dtype!r}")
        if self.min_fill < 0:
            raise SophyInputError(f"replay.min_fill must be >= 0, got {self.min_fill}")


class MultiTableReplay:
    def __init__(self, config: ReplayConfig, shares: Mapping[str, float], obs_dim: int, act_dim: int, batch_size: int):
        if not shares:
            raise SophyInputError("replay needs at least one table")
        self.config = config
        total_share = sum(shares.values()) or 1.0
        def capacity(name: str) -> int:
            if config.capacity_total is None:
                return config.capacity_per_table
            return max(10_000, int(config.capacity_total * shares[name] / total_share))
        self.tables = {name: ReplayTable(name, capacity(name), obs_dim, act_dim, config.obs_dtype) for name in shares}
        self.sampler = StratifiedSampler(self.tables, shares, batch_size, config.seed, config.min_table_rows)
        self.batch_size = int(batch_size)

    @property
    def inserted(self) -> int:
        return sum(t.inserted for t in self.tables.values())

    @property
    def sampled(self) -> int:
        return sum(t.sampled for t in self.tables.values())

    def __len__(self) -> int:
        return sum(len(t) for t in self.tables.values())

    def add(self, table: str, batch: TransitionBatch) -> None:
        if table not in self.tables:
            raise KeyError(f"no replay table {table!r}; tables: {', '.join(self.tables)}")
        self.tables[table].add(batch)

    def ready(self) -> bool:
        """The minimum fill is reached. (The ratio of updates to data is the caller's: the
        trainer's car-steps per update, the gym loop's updates per step.)"""
        return self.inserted >= self.config.min_fill

    def sample(self) -> TransitionBatch:
        return self.sampler.sample()

    def set_shares(self, shares: Mapping[str, float]) -> None:
        """New batch shares for the same tables (a decaying demonstration share, say)."""
        self.sampler.set_shares(shares)

    def batches(self, limit: int) -> Iterator[TransitionBatch]:
        """Up to ``limit`` stratified batches, once the minimum fill is reached."""
        count = 0
        while count < limit and self.ready():
            yield self.sample()
            count += 1

    def fill(self) -> dict[str, int]:
        return {name: len(t) for name, t in self.tables.items()}

    def last_batch_counts(self) -> dict[str, int]:
        """Rows per table in the last stratified batch ({} before the first)."""
        return dict(self.sampler.last_counts or {})

    def phase_histogram(self, sin_col: int, cos_col: int, bins: int = 60) -> dict[str, np.ndarray]:
        """Each table's rows by the phase angle whose sine and cosine (any common scale) sit in
        observation columns ``sin_col`` and ``cos_col``, in ``bins`` bins of [0, 1) of a turn."""
        out = {}
        for name, table in self.tables.items():
            n = len(table)
            sin = table.obs[:n, sin_col].astype(np.float64)
            cos = table.obs[:n, cos_col].astype(np.float64)
            frac = np.mod(np.arctan2(sin, cos) / (2 * np.pi), 1.0)
            out[name] = np.histogram(frac, bins=bins, range=(0.0, 1.0))[0].astype(float)
        return out
