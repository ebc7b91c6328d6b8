"""Race videos: MP4 and GIF of a short recorded race, and what one frame shows."""

import numpy as np
import pytest

from sophy.reports.race_render import BOARD_AT_PX, BOARD_PX, SIZE_PX, _Scene, parse_follow, render_race
from sophy.selection.race import Entry, run_race
from sophy.sim.car import get_car
from sophy.sim.track_io import get_track


@pytest.fixture(scope="module")
def race():
    track = get_track("oval")
    res = run_race(track, get_car("gt3"), [Entry("builtin_ai"), Entry("builtin_ai"), Entry("builtin_ai")],
                   laps=1, time_limit_s=6.0, record=True)
    return track, res


def test_an_mp4_and_a_gif_of_a_recorded_race(race, tmp_path):
    import imageio_ffmpeg

    track, res = race
    steps = len(res.trace["x"])
    assert steps == 60 and set(res.trace) >= {"x", "y", "yaw", "distance", "laps", "last_lap"}
    mp4 = render_race(track, res.trace, ["ai"] * 3, tmp_path / "race.mp4", "mp4", every=2, gap_s=res.gap_s)
    assert mp4.frames == 30 and mp4.path.read_bytes()[4:8] == b"ftyp"
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(mp4.path))
    assert frames == 30
    gif = render_race(track, res.trace, ["ai"] * 3, tmp_path / "race.gif", "gif", follow="all", every=6)
    assert gif.frames == 10 and gif.path.read_bytes()[:6] == b"GIF89a"


def test_a_frame_shows_every_car_the_leaderboard_and_the_clock(race):
    track, res = race
    labels = ["alpha", "beta", "gamma"]
    scene = _Scene(track, res.trace, labels, "leader", res.gap_s, (4.6, 2.0))
    rgb = scene.frame(40)
    assert rgb.shape == (SIZE_PX[1], SIZE_PX[0], 3)
    # Each entry's colour is on the picture (its car, and its dot in the inset).
    for colour in scene.colours:
        target = (np.array(colour[:3]) * 255).round()
        assert (np.abs(rgb.astype(int) - target).sum(axis=2) < 6).sum() > 20, colour
    board = scene.rows.get_text().splitlines()
    assert len(board) == 4 and "leader" in board[1] and all(name in scene.rows.get_text() for name in labels)
    order = np.argsort(-res.trace["distance"][40])
    assert board[1].split()[1] == str(order[0] + 1)  # the leader's grid number heads the table
    assert scene.clock.get_text().strip().startswith("4.0 s")
    y0, x0 = BOARD_AT_PX
    assert rgb[y0:y0 + BOARD_PX[1], x0:x0 + BOARD_PX[0]].min() < 100  # the pasted table has ink


def test_the_camera_choice_is_checked():
    assert parse_follow("leader", 4) == "leader" and parse_follow("all", 4) == "all" and parse_follow("3", 4) == 3
    for bad in ("0", "5", "car"):
        with pytest.raises(ValueError, match="follow"):
            parse_follow(bad, 4)


def test_the_leaderboard_shows_each_cars_penalties_and_warnings(race):
    track, res = race
    trace = dict(res.trace)
    trace["penalty_s"] = np.zeros_like(trace["distance"])
    trace["warnings"] = np.zeros_like(trace["distance"], dtype=np.int64)
    trace["penalty_s"][30:, 2] = 5.0  # car 3: a 5 s penalty from step 30
    trace["warnings"][20:, 1] = 2  # car 2: two warnings
    scene = _Scene(track, trace, ["alpha", "beta", "gamma"], "leader", res.gap_s, (4.6, 2.0))
    scene.frame(40)
    rows = {line.split()[1]: line for line in scene.rows.get_text().splitlines()[1:]}
    assert rows["3"].split()[-1] == "5s" and rows["2"].split()[-1] == "2" and rows["1"].split()[-1] != "5s"
    assert "pen" in scene.rows.get_text().splitlines()[0]
