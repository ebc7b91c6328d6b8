"""The selection pipeline (the paper's Methods, "Selection") as one call: filter, top-up,
n-athlon, committee, round robin, winner. It races and ranks; it logs and registers nothing (the
CLI does).

A candidate that drove no clean lap in the filter races goes no further while another did, and is
never the champion then (the committee may still seat it in the round robin with ``include``);
when none did, the choice is made without that rule and :attr:`Selection.no_clean_lap` says so.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from sophy.selection.candidates import Candidate, load_candidates
from sophy.selection.config import SelectConfig
from sophy.selection.stages import Arena, committee, filter_stage, nathlon_stage, round_robin_stage, serial


@dataclass
class Selection:
    """What the pipeline decided, and the tables behind it."""

    winner: str
    chosen: list[str]  # the committee's pick, in rank order
    tables: dict[str, pd.DataFrame]  # filter, nathlon, and with a round robin standings, cross, races
    round_robin: dict[str, Any] | None = None  # the round robin's result, last race included
    frontier: list[str] = field(default_factory=list)
    no_clean_lap: bool = False  # no candidate drove a clean lap in the filter races

    @property
    def ranked(self) -> pd.DataFrame:
        return self.tables["nathlon"]


def _top_up(filt: pd.DataFrame, by_name: dict[str, Candidate], scfg: SelectConfig) -> list[Candidate]:
    """The Pareto frontier, topped up with the next best filter results when it is thinner than
    ``top_k``, plus the committee's ``include`` list. Only candidates with a clean lap in the
    filter races when there are any (a candidate without one cannot dominate one with one, so
    their frontier flags stand)."""
    if filt["clean_lap"].any():
        filt = filt.loc[filt["clean_lap"]]
    frontier = [by_name[n] for n in filt.loc[filt["pareto"], "candidate"]]
    if len(frontier) < scfg.top_k:
        rest = filt.loc[~filt["pareto"]].sort_values(scfg.filter.minimize, na_position="last")
        frontier += [by_name[n] for n in rest["candidate"][: scfg.top_k - len(frontier)]]
    extra = [by_name[n] for n in scfg.include if n in by_name and by_name[n] not in frontier]
    return frontier + extra


def _champion(order: list[str], clean: set[str]) -> str | None:
    """The first of ``order`` with a clean lap in the filter races; the first of all when no
    candidate has one."""
    if not clean:
        return order[0] if order else None
    return next((n for n in order if n in clean), None)


def run_selection(arena: Arena, cands: list[Candidate], scfg: SelectConfig, double: bool,
                  mapper: Callable | None = None, say: Callable[[str], None] = print) -> Selection:
    """Run every stage on ``cands`` in ``arena`` and return the standings. ``mapper(fn, items)``
    spreads the races (in order, in-process by default); ``double`` counts a team's double."""
    mapper = mapper or serial
    by_name = {c.name: c for c in cands}
    filt = filter_stage(arena, cands, scfg, say, mapper)
    frontier = _top_up(filt, by_name, scfg)
    ranked = nathlon_stage(arena, frontier, scfg, say, mapper).merge(filt, on="candidate", how="left")
    chosen = committee(ranked, scfg)
    tables = {"filter": filt, "nathlon": ranked}
    clean = set(filt.loc[filt["clean_lap"], "candidate"])
    winner = _champion(chosen, clean) or _champion(list(ranked["candidate"]), clean)
    rr = None
    if scfg.round_robin and len(chosen) >= 2:
        qualifying = dict(zip(filt["candidate"], filt["best_lap_s"].fillna(1e9)))
        starter = None
        if scfg.starter.checkpoint:
            starter = load_candidates([("starter", Path(scfg.starter.checkpoint), None)])[0]
        rr = round_robin_stage(arena, by_name, chosen, scfg, qualifying, double, starter, say)
        tables.update(standings=rr["standings"], cross=rr["cross"].reset_index(names="candidate"), races=rr["races"])
        winner = _champion(list(rr["standings"]["candidate"]), clean) or winner
    return Selection(winner, chosen, tables, rr, [c.name for c in frontier], no_clean_lap=not clean)
