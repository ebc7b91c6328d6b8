"""A race, in one package: the set-up, the loop, the stewards and the order.

- :mod:`.lineup`: :class:`Race`, the env's batched race with drivers for its non-agent cars,
  seated from a :class:`Lineup` (the rollouts' training scenarios and evals drive it too);
- :mod:`.run`: :func:`run_race`, one race from a grid or a launch to the flag, with its entries
  (checkpoints, hybrids, the built-in AI, PID drivers), the flag, retirements and the road log;
- :mod:`.stewards`: the penalties, judged every step on the env's race statistics and the foul
  rule the reward prices (:mod:`sophy.env.race_stats`, which also defines the places and the gap
  to the leader, once, for the evals too).

Selection, ``sophy race``, the evals and the benches call it; it calls down to the scenarios (the
drivers), the env and the sim, and nothing above it::

    from sophy.race import Entry, run_race
    result = run_race(track, car, [Entry("a", policy), Entry("builtin_ai")], laps=2, seed=0)
    result.cars[["entry", "place", "penalties", "at_fault_collisions"]]
"""

from sophy.race.lineup import Lineup, Race
from sophy.race.run import Entry, Launch, RaceResult, follow_share, grid_positions, load_racer, run_race
from sophy.race.stewards import Stewards, StewardsConfig, adjusted_standings

__all__ = ["Entry", "Launch", "Lineup", "Race", "RaceResult", "Stewards", "StewardsConfig",
           "adjusted_standings", "follow_share", "grid_positions", "load_racer", "run_race"]
