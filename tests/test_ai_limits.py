"""The built-in AI's learned limit (sophy/sim/ai/limits.py): its profile, its search, its storage."""

import json

import numpy as np
import pytest

from sophy.sim.ai import BuiltinAI, limits
from sophy.sim.car import get_car
from sophy.sim.jit_cache import drop_stale
from sophy.sim.reference import reference_lap
from sophy.sim.track_io import get_track
from sophy.sim.world import World


@pytest.fixture(scope="module")
def oval():
    track = get_track("oval")
    car = get_car("gt3")
    return track, car, reference_lap(track, car)


def test_factors_of_one_give_the_reference_profile_and_a_factor_moves_its_corner(oval):
    track, car, ref = oval
    sector = limits.sectors(track, ref)
    n = sector.max() + 1
    assert n >= 2 and np.all(np.diff(np.flatnonzero(sector != np.roll(sector, 1))) * track.ds_m >= limits.MIN_SECTOR_M)
    np.testing.assert_allclose(limits.limit_speed(track, car, ref, sector, np.ones(n)), ref.speed, rtol=1e-12)
    slower = np.ones(n)
    slower[1] = 0.9
    speed = limits.limit_speed(track, car, ref, sector, slower)
    corner = sector == 1
    # The corner's own minimum comes down by the factor; the profile never rises anywhere.
    assert speed[corner].min() == pytest.approx(0.9 * ref.speed[corner].min(), rel=0.02)
    assert np.all(speed <= ref.speed + 1e-9)


def test_a_round_raises_a_sector_with_margin_and_lowers_one_where_the_car_slid(oval):
    # The oval's sectors: 0 and 2 hold the short straights' braking, 1 and 3 the long banked
    # turns. Turn 1 driven far below its limit has margin; turn 3 far above it slides.
    track, car, ref = oval
    sector = limits.sectors(track, ref)
    factors = np.ones(sector.max() + 1)
    factors[1], factors[3] = 0.8, 1.15
    _, faults = limits.practice(track, car, ref, limits.limit_speed(track, car, ref, sector, factors)[None], sector)
    assert faults[0, :, 3].sum() > 0 and faults[0, :, 1].sum() == 0  # the scene is as scripted
    new, record, cost = limits.learning_round(track, car, ref, sector, factors, 0.04)
    assert new[1] == pytest.approx(0.84) and new[3] == pytest.approx(1.11)
    assert record["faults"] > 0 and np.isfinite(cost)


def test_a_limit_round_trips_through_its_entry_and_a_stale_entry_is_refused(oval):
    track, car, ref = oval
    sector = limits.sectors(track, ref)
    factors = np.linspace(0.9, 1.1, sector.max() + 1)
    limit = limits.AILimit(track.name, car.name, sector, factors, limits.limit_speed(track, car, ref, sector, factors))
    entry = json.loads(json.dumps(limits.to_entry(limit, track, car)))
    back = limits.from_entry(entry, track, car, ref)
    np.testing.assert_array_equal(back.sector, sector)
    np.testing.assert_array_equal(back.factors, factors)
    np.testing.assert_allclose(back.speed, limit.speed, rtol=1e-12)
    assert limits.from_entry({**entry, "version": limits.VERSION + 1}, track, car, ref) is None
    assert limits.from_entry({**entry, "key": "elsewhere"}, track, car, ref) is None


def test_every_shipped_limit_holds_for_its_track_and_car():
    # A shipped entry stale against its track, car or the AI's version would be learned again on
    # each new machine, and differently on each CPU family.
    paths = sorted((limits.CONF_DIR / "ai_limit").glob("*.json"))
    assert paths
    for path in paths:
        track_name, car_name = path.stem.rsplit("_", 1)
        track, car = get_track(track_name), get_car(car_name)
        limit = limits.from_entry(json.loads(path.read_text()), track, car, reference_lap(track, car))
        assert limit is not None, path.name
        assert np.all((limit.factors >= limits.FACTOR_RANGE[0]) & (limit.factors <= limits.FACTOR_RANGE[1]))


def test_each_car_drives_its_own_row_of_the_speed_profiles(oval):
    track, car, ref = oval
    world = World(track, car, 2, 1)
    world.ghost[:] = True
    world.reset(np.ones((2, 1), bool), s=0.0, lateral=float(ref.offset[0]), speed=20.0)
    ai = BuiltinAI(world, pace=0.9, skill_std=0.0, line_std_m=0.0, ref=ref,
                   speed=np.stack([ref.speed, 0.8 * ref.speed]), profile=np.array([0, 1]))
    for _ in range(300):
        world.step(ai.actions())
    assert world.distance_m[0] > world.distance_m[1] + 50.0
    with pytest.raises(ValueError, match="profile"):
        BuiltinAI(world, ref=ref, speed=ref.speed, profile=np.array([0, 1]))


def test_the_jit_cache_follows_the_sources_a_kernel_inlines(tmp_path):
    owner = tmp_path / "driver.py"
    owner.write_text("x = 1\n")
    other = tmp_path / "steering.py"
    other.write_text("y = 1\n")
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    (cache / "driver.ai_actions-1.py311.nbi").write_bytes(b"index")
    drop_stale(owner, [owner, other])  # the first call records the sources
    (cache / "driver.ai_actions-1.py311.nbi").write_bytes(b"index")
    assert not drop_stale(owner, [owner, other])  # unchanged: the cache stays
    assert (cache / "driver.ai_actions-1.py311.nbi").exists()
    other.write_text("y = 2\n")
    assert drop_stale(owner, [owner, other])  # an inlined file changed: the cache goes
    assert not (cache / "driver.ai_actions-1.py311.nbi").exists()
