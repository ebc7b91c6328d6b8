"""The real circuits: Monza, Suzuka, Silverstone and Spa ship in ``circuits/`` (the TUM
racetrack-database's files, LGPL-3.0, unmodified, with their licence and NOTICE) and build by
name on a fresh clone; ``sophy tracks fetch`` downloads the rest of the database, from a folder
or a URL, checked as a track before it lands; a circuit not fetched is a one-line error that
says how."""

import hashlib
import os

import numpy as np
import pytest

from sophy.cli.hydra_entry import expand_track_path
from sophy.cli.main import main
from sophy.core.errors import SophyInputError, TrackError
from sophy.core.paths import SHIPPED_CIRCUITS_DIR
from sophy.sim import track_io

#: The database's files as shipped (sha256): an edit to one fails here (the NOTICE says unmodified).
SHIPPED = {
    "Monza": "4b5993986e67950df1b89efa03a4df02127f07b7213985917f0bad27ad3d48b6",
    "Silverstone": "27c51454e81780a75c353d3e6c9f73dbbcd1e82139782e95bd722ade19736e39",
    "Spa": "952673dfa772427be8a9013b8c1cb5ff5935f85c0c21d2a223adb04c6d640c8a",
    "Suzuka": "b4d3e325edd1e85e4e73765a80f7203b741e6dff5cceec4260390716c10eee67",
}
LENGTH_KM = {"monza": 5.79, "silverstone": 5.89, "spa": 7.00, "suzuka": 5.81}  # the circuits' stated lengths


def _write_tum(path, radius=320.0, points=400):
    """A TUM-format centre line: a closed circle, 5 m either side."""
    a = np.linspace(0.0, 2 * np.pi, points, endpoint=False)
    rows = [f"{radius * np.cos(t):.6f},{radius * np.sin(t):.6f},5.0,5.0" for t in a]
    path.write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + "\n".join(rows) + "\n")
    return path


@pytest.fixture
def circuits(tmp_path, monkeypatch):
    monkeypatch.setenv("SOPHY_CIRCUITS_DIR", str(tmp_path / "circuits"))
    monkeypatch.setattr(track_io, "_CACHE", {})
    return tmp_path / "circuits"


def test_the_real_circuits_ship_unmodified_with_their_licence():
    assert {p.stem: hashlib.sha256(p.read_bytes()).hexdigest() for p in SHIPPED_CIRCUITS_DIR.glob("*.csv")} == SHIPPED
    assert "GNU LESSER GENERAL PUBLIC LICENSE" in (SHIPPED_CIRCUITS_DIR / "LICENSE.LGPL-3.0").read_text()
    notice = (SHIPPED_CIRCUITS_DIR / "NOTICE").read_text()
    assert "TUMFTM/racetrack-database" in notice and "LGPL" in notice and "unmodified" in notice
    assert "Apache License" in (SHIPPED_CIRCUITS_DIR.parent / "LICENSE").read_text()
    assert {track_io.circuit_of(n) for n in track_io.circuit_names()} == set(SHIPPED)


def test_the_named_circuits_build_with_nothing_fetched(circuits):
    assert track_io.circuit_names() == ["monza", "silverstone", "spa", "suzuka"]
    assert not set(track_io.circuit_names()) & set(track_io.track_names())
    assert not circuits.exists()
    for name, km in LENGTH_KM.items():
        track = track_io.get_track(name)
        assert track.length_m / 1000 == pytest.approx(km, rel=0.02), name
        assert len(track.sections) > 5 and {s.kind for s in track.sections} >= {"straight", "curve"}


def test_fetch_the_rest_of_the_database_from_a_folder_and_from_a_url(circuits, tmp_path, capsys):
    src = tmp_path / "clone"
    src.mkdir()
    _write_tum(src / "Austin.csv")
    _write_tum(src / "Zandvoort.csv", radius=500.0)
    assert main(["tracks", "fetch", "austin", "--from", str(src)]) == 0
    assert track_io.get_track("austin").length_m == pytest.approx(2 * np.pi * 320.0, rel=0.01)
    assert "LGPL-3.0" in (circuits / "NOTICE.md").read_text()
    os.environ["SOPHY_CIRCUITS_URL"] = f"file://{src}/{{name}}.csv"
    try:
        assert main(["tracks", "fetch", "Zandvoort"]) == 0
    finally:
        del os.environ["SOPHY_CIRCUITS_URL"]
    assert track_io.get_track("zandvoort").length_m == pytest.approx(2 * np.pi * 500.0, rel=0.01)
    # a fetched circuit trains by name, as the csv template on its file
    assert expand_track_path(["track=austin"]) == ["track=csv", f"track.geometry.csv={circuits / 'Austin.csv'}",
                                                  "track.name=austin"]
    assert main(["tracks", "list"]) == 0
    out = capsys.readouterr().out
    assert "austin" in out and "zandvoort" in out and "monza" in out and "shipped" in out
    # a shipped circuit is never fetched over: the named track reads the shipped file
    assert main(["tracks", "fetch", "monza", "--from", str(src)]) == 0
    assert "shipped" in capsys.readouterr().out and not (circuits / "Monza.csv").exists()


def test_a_broken_file_or_an_unknown_name_fetches_nothing(circuits, tmp_path, capfd):
    src = tmp_path / "clone"
    src.mkdir()
    (src / "Sepang.csv").write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m\n0,0,5,5\nnot,a,number,here\n")
    assert main(["tracks", "fetch", "sepang", "--from", str(src)]) == 2
    assert main(["tracks", "fetch", "nordschleife"]) == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "nordschleife" in err[1]
    assert not (circuits / "Sepang.csv").exists()


def test_a_circuit_not_fetched_is_one_line_that_says_how(circuits):
    with pytest.raises(TrackError, match="sophy tracks fetch sepang") as err:
        track_io.get_track("sepang")
    assert "\n" not in str(err.value) and "LGPL-3.0" in str(err.value)
    with pytest.raises(SophyInputError, match="sophy tracks fetch sepang"):
        expand_track_path(["track=Sepang"])
