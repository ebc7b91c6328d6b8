"""The real circuits: named in the repository, their centre lines (the TUM racetrack-database,
LGPL-3.0) fetched into the circuits folder by ``sophy tracks fetch``, from a folder or a URL;
checked as tracks before they land; a circuit not fetched is a one-line error that says how."""

import numpy as np
import pytest

from sophy.cli.main import main
from sophy.core.errors import TrackError
from sophy.sim import track_io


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


def test_the_real_circuits_are_named_but_not_shipped(circuits):
    assert track_io.circuit_names() == ["monza", "silverstone", "spa", "suzuka"]
    assert not set(track_io.circuit_names()) & set(track_io.track_names())
    with pytest.raises(TrackError, match="sophy tracks fetch monza") as err:
        track_io.get_track("monza")
    assert "\n" not in str(err.value) and "LGPL-3.0" in str(err.value)


def test_fetch_from_a_folder_and_from_a_url(circuits, tmp_path, capsys):
    src = tmp_path / "clone"
    src.mkdir()
    _write_tum(src / "Monza.csv")
    _write_tum(src / "Spa.csv", radius=500.0)
    assert main(["tracks", "fetch", "monza", "--from", str(src)]) == 0
    assert track_io.get_track("monza").length_m == pytest.approx(2 * np.pi * 320.0, rel=0.01)
    assert "LGPL-3.0" in (circuits / "NOTICE.md").read_text()
    import os

    os.environ["SOPHY_CIRCUITS_URL"] = f"file://{src}/{{name}}.csv"
    try:
        assert main(["tracks", "fetch", "spa"]) == 0
    finally:
        del os.environ["SOPHY_CIRCUITS_URL"]
    assert track_io.get_track("spa").length_m == pytest.approx(2 * np.pi * 500.0, rel=0.01)
    assert main(["tracks", "list"]) == 0
    out = capsys.readouterr().out
    assert "not fetched" in out and "silverstone" in out and "suzuka" in out


def test_a_broken_file_or_an_unknown_name_fetches_nothing(circuits, tmp_path, capfd):
    src = tmp_path / "clone"
    src.mkdir()
    (src / "Suzuka.csv").write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m\n0,0,5,5\nnot,a,number,here\n")
    assert main(["tracks", "fetch", "suzuka", "--from", str(src)]) == 2
    assert main(["tracks", "fetch", "nurburgring"]) == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "nurburgring" in err[1]
    assert not (circuits / "Suzuka.csv").exists()
