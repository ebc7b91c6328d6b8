"""Track geometry, sections, projection, CSV import and bad input."""

import numpy as np
import pytest

from sophy.core.errors import TrackError
from sophy.core.paths import SHIPPED_CIRCUITS_DIR
from sophy.sim.car import get_car
from sophy.sim.track_io import build_track, get_track, load_csv
from sophy.sim.world import World

MONZA = SHIPPED_CIRCUITS_DIR / "Monza.csv"


@pytest.mark.parametrize("name,stated", [("seaside", 5209), ("maggiore", 5800), ("sarthe", 13626)])
def test_track_lengths_within_three_percent(tracks, name, stated):
    assert abs(tracks[name].length_m - stated) / stated <= 0.03


def test_oval_is_short(tracks):
    assert 1000 < tracks["oval"].length_m < 2000


def test_sarthe_sections_in_order(tracks):
    names = tracks["sarthe"].section_names()
    order = ["dunlop_chicane", "esses", "tertre_rouge", "mulsanne_1", "mulsanne_chicane_1",
             "mulsanne_2", "mulsanne_chicane_2", "mulsanne_corner", "indianapolis", "arnage",
             "porsche_curves", "ford_chicanes"]
    idx = [names.index(n) for n in order]
    assert idx == sorted(idx)
    kinds = {s.name: s.kind for s in tracks["sarthe"].sections}
    assert kinds["dunlop_chicane"] == kinds["ford_chicanes"] == "chicane"
    assert kinds["mulsanne_1"] == "straight"


def test_seaside_character(tracks):
    t = tracks["seaside"]
    hairpins = [s for s in t.sections if s.name.startswith("hairpin")]
    assert len(hairpins) == 3
    assert any(s.kind == "chicane" for s in t.sections)
    assert 30 <= t.elevation_range_m() <= 45


def test_centre_line_is_closed_and_smooth(tracks):
    for t in tracks.values():
        step = np.hypot(np.diff(np.append(t.x, t.x[0])), np.diff(np.append(t.y, t.y[0])))
        assert step.max() < 1.5 * step.mean()
        assert np.all(np.abs(t.curvature) < 0.1)  # no kinks tighter than R10


def _placed(track, s, n):
    """A world whose cars were launched at arc lengths ``s`` and offsets ``n`` (20 a world)."""
    w = World(track, get_car(track.default_car), len(s) // 20, 20)
    w.reset(np.ones((len(s) // 20, 20), bool), s.reshape(-1, 20), n.reshape(-1, 20))
    return w


def test_projection_recovers_s_and_offset(tracks):
    t = tracks["maggiore"]
    rng = np.random.default_rng(0)
    s = rng.uniform(0, t.length_m, 500)
    n = rng.uniform(-5, 5, 500)
    w = _placed(t, s, n)
    ds = np.mod(w.s - s + t.length_m / 2, t.length_m) - t.length_m / 2
    assert np.abs(ds).max() < 0.5
    assert np.abs(w.lateral - n).max() < 0.3
    # the nearest point is the brute-force nearest
    d2 = (w.state.x[:, None] - t.x[None, :]) ** 2 + (w.state.y[:, None] - t.y[None, :]) ** 2
    np.testing.assert_array_equal(w.track_index, np.argmin(d2, axis=1))


def test_a_car_moved_beyond_the_local_search_is_found_by_the_global_one(tracks):
    t = tracks["maggiore"]
    w = World(t, get_car("gt3"), 1, 2)
    w.reset(np.ones((1, 2), bool), np.array([[100.0, 110.0]]), speed=20.0)
    x, y = t.position(np.array([900.0]), np.array([0.0]))
    w.state.x[0], w.state.y[0] = x[0], y[0]  # teleported far beyond the local search window
    w.step(np.zeros((1, 2, 2)))
    assert abs(w.s[0] - 902.0) < 5.0
    assert abs(w.s[1] - 112.0) < 5.0


def test_projection_reports_sections(tracks):
    t = tracks["sarthe"]
    sec = t.sections[t.section_index("mulsanne_2")]
    mid = (sec.s_start + sec.s_end) / 2
    w = _placed(t, np.full(20, mid), np.zeros(20))
    assert t.sections[w.section[0]].name == "mulsanne_2"


def test_monza_csv_import_length():
    t = load_csv(MONZA)
    assert 5600 < t.length_m < 6000
    assert len(t.sections) > 5
    assert {s.kind for s in t.sections} >= {"straight", "curve"}


def test_malformed_csv_is_a_track_error(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m\n1,2,3\n")
    with pytest.raises(TrackError, match="expected"):
        load_csv(bad)
    bad.write_text("\n".join(f"{i},{i*2},abc,4" for i in range(20)))
    with pytest.raises(TrackError, match="non-numeric"):
        load_csv(bad)
    with pytest.raises(TrackError, match="not found"):
        load_csv(tmp_path / "missing.csv")
    # an open centre line: a 2 km arc whose ends are ~1.3 km apart
    t = np.linspace(0, np.pi, 200)
    bad.write_text("\n".join(f"{650 * np.cos(a):.2f},{650 * np.sin(a):.2f},5,5" for a in t))
    with pytest.raises(TrackError, match="centre line is open"):
        load_csv(bad)


def test_bad_yaml_and_unknown_names(tmp_path):
    with pytest.raises(TrackError, match="unknown track"):
        get_track("nurburgring")
    with pytest.raises(TrackError, match="segment"):
        build_track({"name": "x", "geometry": {"segments": [{"wiggle": 3}]}})
    with pytest.raises(TrackError, match="do not close"):
        build_track({"name": "x", "geometry": {"segments": [{"straight": 100}, {"arc": {"radius": 50, "angle": 90}}]}})
    bad = tmp_path / "broken.yaml"
    bad.write_text("geometry: [unclosed\n")
    with pytest.raises(TrackError, match="malformed YAML"):
        get_track(str(bad))


def _ring(path, n=400):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    path.write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m\n"
                    + "\n".join(f"{400 * np.cos(a):.2f},{250 * np.sin(a):.2f},6,6" for a in t))
    return path


def test_a_csv_sidecar_names_sections_and_sets_widths_walls_and_elevation(tmp_path):
    csv = _ring(tmp_path / "Ring.csv")
    plain = load_csv(csv)
    (tmp_path / "Ring.yaml").write_text(
        "description: an ellipse\nwidth_left_m: 5.0\nwall_offset_m: 6.0\nkerb_m: 0.5\n"
        "elevation: [[0.0, 0.0], [0.5, 12.0]]\n"
        "sections:\n  - {name: pit_straight, start_m: 0}\n  - {name: the_loop, start_m: 300, kind: curve}\n"
    )
    track = load_csv(csv)
    assert track.description == "an ellipse" and track.kerb_m == 0.5
    assert np.allclose(track.width_left, 5.0) and np.allclose(track.width_right, plain.width_right)
    assert np.allclose(track.wall_left - track.width_left, 6.0)
    assert track.elevation_range_m() == pytest.approx(12.0, abs=0.1)
    assert track.section_names() == ["pit_straight", "the_loop"]
    assert track.sections[1].kind == "curve" and track.sections[1].s_start == pytest.approx(300.0)
    # A key given in the config (not None) wins over the sidecar.
    assert load_csv(csv, kerb_m=1.5).kerb_m == 1.5


def test_a_sidecar_renames_automatic_sections_and_rejects_what_it_cannot_use(tmp_path):
    csv = _ring(tmp_path / "Ring.csv")
    first = load_csv(csv).section_names()[0]
    side = tmp_path / "Ring.yaml"
    side.write_text(f"names: {{{first}: la_source}}\n")
    assert load_csv(csv).section_names()[0] == "la_source"
    for text, match in (("names: {turn_99: x}\n", "does not have"), ("colour: red\n", "unknown key"),
                        ("sections:\n  - {name: a, start_m: 500}\n  - {name: b, start_m: 100}\n", "lap order"),
                        ("sections: [1, 2]\n", "list of")):
        side.write_text(text)
        with pytest.raises(TrackError, match=match):
            load_csv(csv)
