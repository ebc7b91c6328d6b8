"""Races that differ, and the foul's price: every race draws its own randomness from its seed
(two races of one bench differ; one seed replays one race exactly), and the reward's ``foul``
component charges what the stewards decide, once, on scripted collisions."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from sophy.agent.config import QRSACConfig
from sophy.agent.policy import Policy
from sophy.env.batched_race import BatchedRace, IdleDriver
from sophy.env.features import FeatureComputer, FeatureConfig
from sophy.env.race_stats import COLLISION, HEAVY_COLLISION, LIGHT_CONTACT, FoulPrice
from sophy.env.rewards import load_reward
from sophy.race.run import Entry, run_race
from sophy.race.stewards import Stewards, StewardsConfig
from sophy.sim.car import get_car
from sophy.sim.ai import PIDDriver
from sophy.sim.reference import reference_lap
from sophy.sim.world import STEP_DT, World

BENCH = Path(__file__).resolve().parents[1] / "bench" / "race_vs_ai.py"


def _bench():
    spec = importlib.util.spec_from_file_location("race_vs_ai", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _ai_race(track, seed):
    car = get_car(track.default_car)
    return run_race(track, car, [Entry("builtin_ai") for _ in range(4)], laps=1, seed=seed, time_limit_s=15.0,
                    record=True)


def test_one_seed_replays_one_race_and_another_seed_differs(tracks):
    a, b, c = (_ai_race(tracks["maggiore"], seed) for seed in (3, 3, 4))
    for key in ("x", "y", "distance"):
        np.testing.assert_array_equal(a.trace[key], b.trace[key])
    assert a.cars.equals(b.cars)
    assert not np.allclose(a.trace["x"][0], c.trace["x"][0])  # the grid itself is jittered
    assert np.abs(a.trace["distance"][-1] - c.trace["distance"][-1]).max() > 1.0


def test_two_races_of_the_bench_on_one_grid_differ(tracks):
    bench = _bench()
    track = tracks["oval"]
    car = get_car(track.default_car)
    features = FeatureConfig()
    world = World(track, car, 1, 1)
    policy = Policy(FeatureComputer(world, features).size, 2, QRSACConfig(hidden=[16, 16]), seed=0)
    cfg = StewardsConfig()
    race = lambda seed: bench.team_race(track, car, policy, features, 1, seed, None, swap=False, double=False,  # noqa: E731
                                        stewards=cfg, alone_mps=30.0)
    first, again, other = race(0), race(0), race(2)  # races 1 and 3 of a bench: the same grid
    assert first == again
    assert first != other


def _scripted(track, s, lateral, speed, target_lateral, steps):
    """PID cars holding ``target_lateral`` at their launch speeds, all agent cars of one race:
    the reward's foul component per step and car, and the stewards after ``steps``."""
    n = len(s)
    car = get_car("gt3")
    race = BatchedRace(track, car, 1, n, np.ones((1, n), bool), load_reward("maggiore"), opponents=IdleDriver(1, n))
    race.reset(np.ones((1, n), bool), np.array([s]), np.array([lateral]), np.array([speed]))
    driver = PIDDriver(race.world, np.array([target_lateral]), np.array([speed]))
    stewards = Stewards(race.world, race.stats, reference_lap(track, car))
    fouls = []
    for _ in range(steps):
        fouls.append(race.step(driver.actions().reshape(-1, 2)).components["foul"])
        stewards.update()
    stewards.finish()
    return np.array(fouls), stewards


@pytest.mark.parametrize("case, verdict", [
    (([20.0, 40.0], [0.0, 0.0], [35.0, 20.0], [0.0, 0.0], 30), HEAVY_COLLISION),  # a rear-end at 15 m/s
    (([20.0, 40.0], [0.0, 0.0], [23.0, 20.0], [0.0, 0.0], 70), COLLISION),  # at 3 m/s
    (([34.6, 40.0], [0.0, 0.0], [20.8, 20.0], [0.0, 0.0], 30), LIGHT_CONTACT),  # a touch: a warning, no time
    (([40.0, 40.5], [2.5, -2.5], [25.0, 25.0], [-2.5, -2.5], 30), HEAVY_COLLISION),  # a side-swipe, fast across
])
def test_the_foul_component_charges_what_the_stewards_decide(tracks, case, verdict):
    fouls, stewards = _scripted(tracks["oval"], *case)
    log = stewards.log()
    assert log["incident"].tolist() == [verdict]  # one decision, on car 1; the car hit gets none
    row = log.iloc[0]
    charged = np.flatnonzero(fouls[:, 0])
    assert not fouls[:, 1].any()
    assert -fouls[:, 0].sum() == pytest.approx(stewards.penalty_s[0]) == pytest.approx(row.penalty_s)
    if row.penalty_s > 0:
        # one event, in the step the stewards decided it, not a flag on every step of contact
        assert charged.tolist() == [int(round(row.time_s / STEP_DT)) - 1]
    else:
        assert charged.size == 0


def test_the_price_is_the_stewards_scale():
    cfg = StewardsConfig(collision_penalty_s=3.0, heavy_penalty_s=7.0, heavy_mps=6.0, warn_below_mps=0.5)
    price = cfg.price
    assert price == FoulPrice(0.5, 6.0, 3.0, 7.0)
    assert [price.verdict(v) for v in (0.4, 0.5, 5.9, 6.0)] == [
        (LIGHT_CONTACT, 0.0), (COLLISION, 3.0), (COLLISION, 3.0), (HEAVY_COLLISION, 7.0)]
    np.testing.assert_array_equal(price.charge_s([0.4, 0.5, 5.9, 6.0]), [0.0, 3.0, 3.0, 7.0])
    assert FoulPrice() == StewardsConfig().price  # the reward prices at the stewards' defaults
