"""The race owns its set-up: launches (racing or parked, agents or not, ghosts or not) and the
drivers of its non-agent cars, seated from a lineup."""

import numpy as np

from sophy.env.rewards import load_reward
from sophy.scenarios.opponents import KIND_AI, KIND_NONE, KIND_PID
from sophy.race.lineup import Lineup, Race
from sophy.sim.car import get_car
from sophy.sim.reference import reference_lap


def _race(track, n_worlds=2, n_cars=4):
    car = get_car(track.default_car)
    return Race(track, car, n_worlds, n_cars, load_reward("maggiore"), reference_lap(track, car), seed=1)


def test_a_launch_places_parks_and_marks_agents_and_ghosts(tracks):
    race = _race(tracks["maggiore"])
    cars = np.arange(4, 8)  # world 1
    obs = race.launch(cars, [100.0, 90.0, 80.0, 70.0], 0.0, 20.0, 0.0, active=[True, True, True, False],
                      agent=[True, False, False, False], ghost=True)
    w = race.world
    assert race.agent_cars.tolist() == [4] and obs.shape == (1, race.obs_dim)
    assert w.active[4:7].all() and not w.active[7] and not w.active[:4].any()
    assert w.ghost.tolist() == [False, True]
    np.testing.assert_allclose(w.s[4:7], [100.0, 90.0, 80.0], atol=0.5)
    assert race.time_limit_s is None
    step = race.step(np.zeros((1, 2)))
    assert not step.truncated.any()
    race.retire([5])
    assert not w.active[5]


def test_seated_drivers_drive_and_a_new_lineup_replaces_the_old(tracks):
    race = _race(tracks["maggiore"], n_worlds=1, n_cars=4)
    cars = np.arange(4)
    race.launch(cars, [60.0, 50.0, 40.0, 30.0], 0.0, 25.0, 0.0, agent=[True, False, False, False])
    race.seat(cars, Lineup.of(ai=([1, 2], [0.9, 0.95]), pid=([3], [1.0], [30.0])))
    assert race.drivers.kind.tolist() == [KIND_NONE, KIND_AI, KIND_AI, KIND_PID]
    np.testing.assert_allclose(race.drivers.ai.pace[[1, 2]], [0.9, 0.95])
    a = race.drivers.actions().reshape(-1, 2)
    assert np.abs(a[1:]).sum() > 0 and not a[0].any()  # the agent's car is the policy's
    race.seat(cars, Lineup.of(pid=([1, 2, 3], [0.0, 0.0, 0.0], [20.0, 20.0, 20.0])))
    assert race.drivers.kind.tolist() == [KIND_NONE, KIND_PID, KIND_PID, KIND_PID]
    race.seat(cars, Lineup())
    assert not race.drivers.actions().any()  # nobody drives
