"""Observation features: spec, egocentric frame, span, standardisation, nearby cars."""

import math

import numpy as np
import pytest

from sophy.env.features import CLIP, FeatureComputer, FeatureConfig, FeatureSpec
from sophy.sim.car import get_car
from sophy.sim.world import World

PAPER_FEATURES = [
    "velocity", "angular_velocity", "acceleration", "tyre_load", "slip_angle", "progress",
    "inclination", "heading_to_centre_line", "course_left", "course_centre", "course_right",
    "wall_contact", "off_course", "steering", "throttle", "brake", "car_contact", "slipstream",
    "nearby_position", "nearby_velocity", "nearby_acceleration", "nearby_present",
]


def standardise(raw, lo, hi):
    """``(x - mean) / std`` of a uniform variable on ``[lo, hi]``, clipped to ``[-CLIP, CLIP]``."""
    z = (raw - (lo + hi) / 2.0) * (math.sqrt(12.0) / (hi - lo))
    return np.clip(z, -CLIP, CLIP)


def world_on(track, n_cars=1):
    return World(track, get_car("gt3"), 1, n_cars)


def test_spec_shapes_and_slices(tracks):
    spec = FeatureSpec.default()
    assert [f.name for f in spec.features] == PAPER_FEATURES
    sl = spec.slices()
    stop = 0
    for f in spec.features:
        assert sl[f.name].start == stop and sl[f.name].stop - sl[f.name].start == f.size
        stop = sl[f.name].stop
    assert stop == spec.size == 626
    assert spec.features[8].size == 180  # 60 points x (x, y, z) per line: 540 in all
    lo, hi = spec.ranges()
    assert lo.shape == hi.shape == (spec.size,) and np.all(hi > lo)
    w = world_on(tracks["oval"], 3)
    w.reset(np.ones((1, 3), bool), np.array([[10.0, 30.0, 50.0]]), speed=20.0)
    obs = FeatureComputer(w)(np.array([0, 2]))
    assert obs.shape == (2, spec.size) and obs.dtype == np.float32
    assert np.isfinite(obs).all() and np.abs(obs).max() <= CLIP


def course(fc, obs_raw, line):
    return obs_raw[0, fc.slices[line]].reshape(-1, 3)


def test_egocentric_points_on_a_straight(tracks):
    w = world_on(tracks["oval"])
    w.reset(np.ones((1, 1), bool), 20.0, lateral=0.0, speed=0.0)  # main straight, on the centre line
    fc = FeatureComputer(w)
    raw = fc.raw(np.array([0]))
    centre, left, right = (course(fc, raw, n) for n in ("course_centre", "course_left", "course_right"))
    # A point straight ahead is at +x, on the centre line y ~ 0; the left edge is at +y.
    assert np.all(np.diff(centre[:, 0]) > 0) and centre[0, 0] == pytest.approx(0.0, abs=0.05)
    np.testing.assert_allclose(centre[:30, 1], 0.0, atol=0.05)
    width_left = tracks["oval"].width_left[0]
    np.testing.assert_allclose(left[:30, 1], width_left, atol=0.05)
    assert np.all(right[:30, 1] < 0)
    # Turning the car 90 degrees left puts the points ahead of the track on its right (-y).
    w.state.yaw[0] += np.pi / 2
    turned = course(fc, fc.raw(np.array([0])), "course_centre")
    assert turned[-1, 1] < -50 and abs(turned[-1, 0]) < 1.0


def test_span_scales_with_speed_above_the_minimum(tracks):
    w = world_on(tracks["oval"], 1)
    fc = FeatureComputer(w, FeatureConfig(min_span_m=60.0))
    for speed, span in ((0.0, 60.0), (5.0, 60.0), (30.0, 180.0)):
        w.reset(np.ones((1, 1), bool), 10.0, speed=speed)
        centre = course(fc, fc.raw(np.array([0])), "course_centre")
        assert centre[-1, 0] == pytest.approx(span, rel=0.01)  # the span along a straight


def test_standardisation_maps_uniform_range_to_mean_0_std_1():
    rng = np.random.default_rng(0)
    lo, hi = np.array([-3.0, 0.0, 100.0]), np.array([5.0, 1.0, 4000.0])
    x = rng.uniform(lo, hi, size=(200_000, 3))
    z = standardise(x, lo, hi)
    np.testing.assert_allclose(z.mean(axis=0), 0.0, atol=0.01)
    np.testing.assert_allclose(z.std(axis=0), 1.0, atol=0.01)
    assert standardise(np.array([1e9]), np.array([0.0]), np.array([1.0]))[0] == CLIP


def test_computer_standardises_with_the_spec(tracks):
    # A car at 25 m/s straight down the oval's centre line: the standardised velocity is
    # (25 - mid) * sqrt(12) / range of the spec's bounds, worked out here by hand, and the
    # heading to the centre line is (sin 0, cos 0) standardised on [-1, 1].
    w = world_on(tracks["oval"])
    w.reset(np.ones((1, 1), bool), 20.0, speed=25.0)
    fc = FeatureComputer(w)
    obs = fc(np.array([0]))[0]
    sl = fc.spec.slices()
    feats = {f.name: f for f in fc.spec.features}
    vel = feats["velocity"]
    lo, hi = np.broadcast_to(vel.lo, (vel.size,))[0], np.broadcast_to(vel.hi, (vel.size,))[0]
    assert obs[sl["velocity"]][0] == pytest.approx((25.0 - (lo + hi) / 2) * np.sqrt(12.0) / (hi - lo), abs=1e-4)
    heading = obs[sl["heading_to_centre_line"]]
    assert heading == pytest.approx([0.0, min(np.sqrt(3.0), CLIP)], abs=1e-4)  # cos 0 = 1 -> sqrt(12)/2


def test_nearby_cars_in_bounds_nearest_first(tracks):
    w = world_on(tracks["oval"], 4)
    # agent at 100 m; others at +10 m (left lane), -5 m, +150 m (out of the 80 m bound)
    w.reset(np.ones((1, 4), bool), np.array([[100.0, 110.0, 95.0, 250.0]]), lateral=np.array([[0, 3.0, 0, 0]]), speed=20.0)
    fc = FeatureComputer(w, FeatureConfig(max_nearby=3))
    raw = fc.raw(np.array([0]))[0]
    pos = raw[fc.slices["nearby_position"]].reshape(3, 2)
    present = raw[fc.slices["nearby_present"]]
    np.testing.assert_array_equal(present, [1, 1, 0])
    np.testing.assert_allclose(pos[0], [-5.0, 0.0], atol=0.1)
    np.testing.assert_allclose(pos[1], [10.0, 3.0], atol=0.1)
    np.testing.assert_array_equal(pos[2], [0.0, 0.0])
    vel = raw[fc.slices["nearby_velocity"]].reshape(3, 2)
    np.testing.assert_allclose(vel[:2], 0.0, atol=1e-6)  # same speed, same heading
