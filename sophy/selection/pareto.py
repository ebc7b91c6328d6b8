"""The single-race filter: the Pareto frontier of lap time against off-course and collisions."""

from __future__ import annotations

import numpy as np
import pandas as pd


def pareto_front(table: pd.DataFrame, minimize: list[str]) -> pd.Series:
    """A boolean mask of the rows that no other row dominates, all columns minimised.

    Row b dominates row a when b is no worse in every column and strictly better in one. Exact
    duplicates do not dominate each other, so both stay; a single row is its own frontier. A
    missing value (no timed lap) counts as the worst possible.
    """
    if table.empty:
        return pd.Series([], dtype=bool, index=table.index)
    missing = [c for c in minimize if c not in table.columns]
    if missing:
        raise KeyError(f"pareto_front: no column(s) {missing}")
    x = table[minimize].to_numpy(dtype=float)
    x = np.where(np.isnan(x), np.inf, x)
    no_worse = (x[None, :, :] <= x[:, None, :]).all(axis=2)  # [a, b]: b no worse than a
    better = (x[None, :, :] < x[:, None, :]).any(axis=2)
    dominated = (no_worse & better).any(axis=1)
    return pd.Series(~dominated, index=table.index)
