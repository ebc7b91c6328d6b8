"""Selection building blocks: the Pareto filter, team scoring and the round-robin schedule."""

import numpy as np
import pandas as pd
import pytest

from sophy.selection.pareto import pareto_front
from sophy.selection.round_robin import schedule
from sophy.selection.scoring import place_points, team_points

COLS = ["lap_s", "off_course_s", "collisions"]


def frontier(rows):
    return list(pareto_front(pd.DataFrame(rows, columns=COLS), COLS))


def test_pareto_known_frontiers():
    rows = [
        [100.0, 0.0, 2],  # fast, clean, some contact: frontier
        [101.0, 0.0, 0],  # slower but no contact: frontier
        [102.0, 1.0, 3],  # dominated by both
        [99.0, 5.0, 5],   # fastest: frontier
    ]
    assert frontier(rows) == [True, True, False, True]


def test_pareto_ties_duplicates_single_row_and_missing_laps():
    assert frontier([[100.0, 0.0, 1], [100.0, 0.0, 1]]) == [True, True]  # duplicates both stay
    assert frontier([[100.0, 0.0, 1], [100.0, 0.0, 0]]) == [False, True]  # a tie on two, better on one
    assert frontier([[120.0, 3.0, 2]]) == [True]
    assert frontier([[np.nan, 0.0, 0], [100.0, 0.0, 0]]) == [False, True]  # no lap is the worst
    assert pareto_front(pd.DataFrame(columns=COLS), COLS).empty


def test_team_scoring_with_double_and_fewer_cars():
    assert [place_points(p) for p in range(1, 10)] == [10, 8, 6, 5, 4, 3, 2, 1, 0]
    teams = {f"a{i}": "A" for i in range(4)} | {f"b{i}": "B" for i in range(4)}
    order = ["a0", "b0", "a1", "b1", "a2", "b2", "a3", "b3"]
    assert team_points(order, teams) == {"A": 10 + 6 + 4 + 2, "B": 8 + 5 + 3 + 1}
    assert team_points(order, teams, double=True) == {"A": 44, "B": 34}
    small = {"a": "A", "b": "B", "c": "B"}
    assert team_points(["c", "a", "b"], small) == {"A": 8, "B": 16}
    assert sum(team_points(order, teams).values()) == 39


def test_round_robin_pair_counts_and_side_swaps():
    cands = ["p1", "p2", "p3", "p4"]
    races = schedule(cands, races_per_pair=3, team_size=4, qualifying={"p3": 100.0, "p1": 101.0})
    assert len(races) == 6 * 3
    pairs = {}
    for r in races:
        pairs.setdefault(r.pair, []).append(r)
        assert len(r.grid) == 8 and r.grid[0::2] == (r.odd,) * 4 and r.grid[1::2] == (r.even,) * 4
    assert len(pairs) == 6 and all(len(v) == 3 for v in pairs.values())
    first = pairs[("p1", "p3")]
    assert [r.odd for r in first] == ["p3", "p1", "p3"]  # the better qualifier starts on pole, then sides swap
    with pytest.raises(ValueError):
        schedule(["x", "x"])


def filter_table(rows):
    """A filter table by hand: candidate, best lap (nan: no clean lap), off course, at fault, penalties."""
    t = pd.DataFrame(rows, columns=["candidate", "best_lap_s", "off_course_s", "at_fault_collisions", "penalties"])
    t["clean_lap"] = t["best_lap_s"].notna()
    t["pareto"] = pareto_front(t, ["best_lap_s", "off_course_s", "at_fault_collisions", "penalties"])
    return t


def test_candidates_without_a_clean_lap_go_no_further_while_another_has_one():
    from sophy.selection.config import SelectConfig
    from sophy.selection.pipeline import _champion, _top_up

    t = filter_table([["a", np.nan, 0.0, 0, 0],  # no clean lap, nothing else against it: on the frontier
                      ["b", 101.0, 3.0, 0, 1],
                      ["c", 103.0, 4.0, 1, 1]])
    assert t["pareto"].tolist() == [True, True, False]
    by_name = {n: n for n in t["candidate"]}
    assert _top_up(t, by_name, SelectConfig(top_k=2)) == ["b", "c"]  # topped up from the clean ones
    assert _top_up(t, by_name, SelectConfig(top_k=2, include=["a"])) == ["b", "c", "a"]  # the committee's call
    assert _champion(["a", "c", "b"], {"b", "c"}) == "c"  # a round robin won by a, but a drove no clean lap
    assert _champion(["a", "c"], set()) == "a"  # none has one: the order decides
    none = filter_table([["a", np.nan, 0.0, 0, 0], ["b", np.nan, 1.0, 0, 0]])
    assert _top_up(none, {"a": "a", "b": "b"}, SelectConfig(top_k=1)) == ["a"]


def test_the_filter_minimises_the_collisions_a_candidate_caused_and_its_penalties():
    from sophy.selection.config import SelectConfig

    assert SelectConfig().filter.minimize == ["best_lap_s", "off_course_s", "at_fault_collisions", "penalties"]
    # Being hit often does not keep a candidate off the frontier.
    t = filter_table([["hit", 100.0, 0.0, 0, 0], ["hitter", 100.0, 0.0, 2, 1]])
    assert t["pareto"].tolist() == [True, False]


def test_the_stewards_yaml_holds_the_defaults():
    from pathlib import Path

    import yaml

    from sophy.race.stewards import StewardsConfig

    conf = yaml.safe_load((Path(__file__).resolve().parents[1] / "conf" / "select.yaml").read_text())
    assert StewardsConfig(**conf["select"]["stewards"]) == StewardsConfig()
    assert conf["select"]["filter"]["minimize"] == ["best_lap_s", "off_course_s", "at_fault_collisions", "penalties"]
