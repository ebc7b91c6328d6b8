"""The round-robin schedule: every pair of candidates races ``races_per_pair`` N v N races.

Each race seats the two teams on alternating grid slots: one on the odd positions (1, 3, 5, 7),
the other on the even ones. In the first race of a pair the better qualifier takes the odd
positions (pole); the sides swap from race to race.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class RaceSlot:
    pair: tuple[str, str]
    race: int  # 0-based index within the pair
    odd: str  # the candidate on the odd grid positions (1, 3, 5, ...)
    even: str
    grid: tuple[str, ...]  # candidate per grid position, pole first


def schedule(
    candidates: Sequence[str],
    races_per_pair: int = 2,
    team_size: int = 4,
    qualifying: Mapping[str, float] | None = None,
) -> list[RaceSlot]:
    if len(set(candidates)) != len(candidates):
        raise ValueError("candidates must be distinct")
    if races_per_pair < 1 or team_size < 1:
        raise ValueError("races_per_pair and team_size must be >= 1")
    q = qualifying or {}
    out = []
    for a, b in itertools.combinations(candidates, 2):
        first, second = sorted((a, b), key=lambda c: (q.get(c, float("inf")), list(candidates).index(c)))
        for r in range(races_per_pair):
            odd, even = (first, second) if r % 2 == 0 else (second, first)
            grid = tuple(odd if k % 2 == 0 else even for k in range(2 * team_size))
            out.append(RaceSlot((a, b), r, odd, even, grid))
    return out
