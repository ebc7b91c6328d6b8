"""The minimum-curvature racing line against answers known in closed form, and its convergence."""

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.optimize import lsq_linear

from sophy.sim.car import get_car
from sophy.sim.reference import line_margin_m, racing_line, reference_lap
from sophy.sim.racing_line import (
    REL_TOL, LineSolveError, box_least_squares, solve_line,
)
from sophy.sim.track import Track
from sophy.sim.track_io import build_track


def _solve(track: Track, margin: float = 0.5, **kw):
    step = 4
    idx = np.arange(0, track.n_points, step)
    hi = track.width_left[idx] - margin
    lo = -(track.width_right[idx] - margin)
    return idx, solve_line(track.x[idx], track.y[idx], track.normal[idx], lo, hi, track.s[idx], **kw)


def test_box_least_squares_matches_a_dense_reference():
    rng = np.random.default_rng(0)
    m = 60
    A = sp.random(90, m, density=0.1, random_state=1) + sp.identity(90, format="csr")[:, :m]
    b = rng.normal(size=90) * 3
    lo, hi = -np.abs(rng.normal(size=m)) * 0.3, np.abs(rng.normal(size=m)) * 0.3
    x = box_least_squares(A.tocsc(), b, lo, hi)
    ref = lsq_linear(A.toarray(), -b, bounds=(lo, hi), method="bvls", tol=1e-14).x
    assert np.abs(x - ref).max() < 1e-8
    assert ((x <= lo + 1e-12) | (x >= hi - 1e-12)).sum() > 5  # the bounds were binding


def test_a_circle_of_constant_width_takes_its_outer_edge():
    radius, half = 100.0, 6.0
    th = np.linspace(0, 2 * np.pi, 628, endpoint=False)
    track = Track("circle", radius * np.cos(th), radius * np.sin(th), np.full(628, half), np.full(628, half))
    _, sol = _solve(track, margin=1.0)
    outer = -(half - 1.0)  # the track turns left, so its outside is to the right
    assert np.abs(sol.offset - outer).max() < 1e-3
    # ∫ κ² ds of a circle is 2π / R.
    assert sol.objective == pytest.approx(2 * np.pi / (radius + half - 1.0), rel=1e-3)
    assert sol.objective < sol.start_objective


def test_a_wiggly_track_whose_outer_edge_is_a_circle_is_driven_on_that_circle():
    # Among closed curves inside a disc, the disc's own circle has the least ∫ κ² ds (2π / R).
    # The centre line wiggles (±1.5 m, 7 waves); the right (outer) limit is the circle of radius
    # 100 m, placed along each station's normal exactly, and the left limit is generous.
    n_pts, radius = 2400, 100.0
    th = np.linspace(0, 2 * np.pi, n_pts, endpoint=False)
    r = 96.0 + 1.5 * np.sin(7 * th)
    track = Track("wiggle", r * np.cos(th), r * np.sin(th), np.full(n_pts, 8.0), np.full(n_pts, 8.0))
    c = np.stack([track.x, track.y], 1)
    nrm = track.normal
    # |c + t nrm| = R, the root with t < 0 (to the right, outwards).
    bq = (c * nrm).sum(1)
    t = -bq - np.sqrt(bq**2 - ((c * c).sum(1) - radius**2))
    margin = 1.0
    wide = Track("wiggle", track.x, track.y, np.full(n_pts, 8.0), -t + margin)
    idx, sol = _solve(wide, margin=margin)
    assert np.abs(wide.curvature).max() > 1 / 60  # the centre line is far from a circle
    assert np.abs(sol.offset - t[idx]).max() < 0.01
    assert sol.objective == pytest.approx(2 * np.pi / radius, rel=1e-3)


def test_the_line_touches_the_inside_at_a_hairpin_apex():
    # A triangle of 300 m straights joined by 120° hairpins of 12 m radius, 12 m wide.
    turn = [{"straight": 300.0}, {"arc": {"radius": 12.0, "angle": 120}}]
    track = build_track({"name": "triangle", "ds_m": 1.0, "width_m": 12.0, "segments": turn * 3})
    idx, sol = _solve(track, margin=1.0)
    first = track.s[idx] < 400.0
    apex = int(np.argmax(np.where(first, track.curvature[idx], 0.0)))
    # Left-hand hairpins: the inside is the left edge, the upper bound; the approach is wide.
    assert sol.offset[apex] == pytest.approx(sol.hi[apex], abs=0.05)
    entry = int(np.argmin(np.abs(track.s[idx] - (track.s[idx][apex] - 60.0))))
    assert sol.offset[entry] == pytest.approx(sol.lo[entry], abs=0.05)
    assert sol.at_limit_share > 0.3


def test_convergence_is_checked_not_assumed():
    track = build_track({"name": "hairpin", "ds_m": 1.0, "width_m": 12.0, "segments": [
        {"straight": 300.0}, {"arc": {"radius": 20.0, "angle": 180}},
        {"straight": 300.0}, {"arc": {"radius": 20.0, "angle": 180}}]})
    _, sol = _solve(track)
    assert 0 <= sol.predicted_gain < REL_TOL
    with pytest.raises(LineSolveError, match="did not converge"):
        _solve(track, max_iter=1)


def test_the_shipped_lines_use_their_width(tracks):
    car = get_car("gt3")
    offset, sol = racing_line(tracks["maggiore"], line_margin_m(car))
    assert sol.at_limit_share > 0.3
    assert np.all(offset <= tracks["maggiore"].width_left - line_margin_m(car) + 1e-6)
    assert reference_lap(tracks["maggiore"], car).lap_time_s < 108.0  # 112.3 s with the old ADMM line


def test_the_margin_keeps_every_tyre_on_tarmac():
    for name in ("gt3", "road", "x2019"):
        car = get_car(name)
        assert car.track_width_m / 2 < line_margin_m(car) < car.width_m / 2 + 0.4
