"""Team scoring of the exhibition races: 10-8-6-5-4-3-2-1 by finishing place, some tracks double."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

POINTS = (10, 8, 6, 5, 4, 3, 2, 1)


def place_points(place: int, double: bool = False) -> int:
    """Points for a 1-based finishing place; places past 8 score nothing."""
    if place < 1:
        raise ValueError("places start at 1")
    base = POINTS[place - 1] if place <= len(POINTS) else 0
    return 2 * base if double else base


def team_points(finish_order: Sequence[str], team_of: Mapping[str, str], double: bool = False) -> dict[str, int]:
    """Points per team for one race; ``finish_order`` lists car ids first to last.

    With fewer than 8 cars the places still score 10, 8, 6, ... from the top. Teams without a
    finisher appear with 0.
    """
    scores = {team: 0 for team in team_of.values()}
    for place, car in enumerate(finish_order, start=1):
        scores[team_of[car]] += place_points(place, double)
    return scores
