"""The built-in AI laps every shipped track and the real circuits validly: 4 cars, 2 laps."""

import pytest

from sophy.scenarios.ai_check import check_ai_laps
from sophy.sim.track_io import circuit_names, get_track, track_names


def _assert_valid(check):
    assert min(check.laps_completed) >= 2, check
    assert check.invalid_laps == 0, check
    assert check.wall_contact_s == 0.0, check
    assert check.off_course_s == 0.0, check
    # The AI is clearly slower than the limit, by about its pace.
    assert 0.95 / check.ai_pace < check.pace_ratio < 1.12 / check.ai_pace, check


@pytest.mark.parametrize("name", track_names())
def test_four_ai_cars_finish_two_valid_laps_on_every_shipped_track(name):
    _assert_valid(check_ai_laps(get_track(name)))


@pytest.mark.parametrize("name", circuit_names())
def test_four_ai_cars_finish_two_valid_laps_on_the_real_circuits(name):
    _assert_valid(check_ai_laps(get_track(name)))
