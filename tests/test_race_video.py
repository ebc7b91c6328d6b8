"""Race videos: MP4 and GIF of a short recorded race, and what one frame shows."""

import numpy as np
import pytest

from sophy.reports.race_render import (BOARD_AT_PX, BOARD_EVERY_STEPS, BOARD_MAX_PX, CLASSIFICATION_S, INSET_AT_PX, MAIN_W_PX, SIZE_PX,
                                       TITLE_S, _Scene, parse_follow, render_race, short_name)
from sophy.race.run import Entry, run_race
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
    w, h = scene.board.size_px
    assert rgb[y0:y0 + h, x0:x0 + w].min() < 100  # the pasted table has ink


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


LONG_LABELS = ["models:/sophy-maggiore@champion", "runs/train/2026-12-17_09-00-00/checkpoints/epoch_0123/checkpoint.pt",
               "builtin_ai", "a_very_long_candidate_name_indeed"]


@pytest.mark.parametrize("n", [4, 20])
def test_every_leaderboard_column_fits_the_frame(n):
    from PIL import Image, ImageDraw

    track = get_track("oval")
    res = run_race(track, get_car("gt3"), [Entry("builtin_ai") for _ in range(n)], laps=1, time_limit_s=3.0,
                   record=True)
    trace = dict(res.trace)
    trace["penalty_s"] = np.full_like(trace["distance"], 15.0)  # the widest entries every column can hold
    trace["warnings"] = np.full_like(trace["distance"], 9, dtype=np.int64)
    trace["last_lap"] = np.full_like(trace["distance"], 129.99)
    labels = (LONG_LABELS * 5)[:n]
    scene = _Scene(track, trace, labels, "leader", res.gap_s * 100.0, (4.6, 2.0))
    rgb = scene.frame(len(trace["x"]) - 1)
    assert scene.board.fits
    w, h = scene.board.size_px
    y0, x0 = BOARD_AT_PX
    assert x0 >= MAIN_W_PX and x0 + w <= SIZE_PX[0] and y0 + h <= min(SIZE_PX[1], INSET_AT_PX[0])
    assert w <= BOARD_MAX_PX[0] and h <= BOARD_MAX_PX[1]
    lines = scene.rows.get_text().splitlines()
    assert len(lines) == n + 1 and all(len(line.split()) == 8 for line in lines[1:])  # every column has its value
    # What was drawn: the text's own box, at the board's offsets, inside the board, so inside the frame.
    box = ImageDraw.Draw(Image.new("RGB", (1, 1))).multiline_textbbox((18, 4), scene.rows.get_text(),
                                                                      font=scene.rows.font, spacing=4)
    assert box[2] <= w and box[3] <= h
    assert rgb[y0:y0 + h, x0 + w - 12:x0 + w - 2].min() < 160  # the last column ('w') has ink at the right edge


def test_names_fit_their_column():
    assert [short_name(x) for x in LONG_LABELS] == ["champion", "ep123", "AI", "a_very_l~"]
    assert all(len(short_name(x)) <= 9 for x in LONG_LABELS)


def test_the_video_opens_on_its_title_and_holds_the_classification_at_the_end(race, tmp_path):
    from PIL import Image, ImageSequence

    track, res = race
    fps = 5
    gif = render_race(track, res.trace, ["ai"] * 3, tmp_path / "race.gif", "gif", every=6, fps=fps, gap_s=res.gap_s,
                      title={"track": "oval", "car": "gt3", "laps": 1}, results=res.cars)
    opening, closing = int(TITLE_S * fps), int(CLASSIFICATION_S * fps)
    assert gif.frames == opening + 10 + closing
    frames = [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(Image.open(gif.path))]
    # GIF writers merge identical frames into one longer frame: count the time each picture is shown.
    shown = [f.info.get("duration", 0) for f in ImageSequence.Iterator(Image.open(gif.path))]
    assert sum(shown) == pytest.approx(gif.frames * 1000 / fps, abs=gif.frames)
    last = frames[-1]
    held = 0.0
    for frame, ms in zip(frames[::-1], shown[::-1]):
        if not np.array_equal(frame, last):
            break
        held += ms / 1000
    assert held >= CLASSIFICATION_S - 1e-6  # the last 3 s are the classification...
    assert not np.array_equal(frames[0], last) and frames[0].mean() < 60  # ...and the first, the (dark) title card


@pytest.fixture(scope="module")
def two_laps():
    """Three AI cars, 2 laps of the oval, recorded to the last car's flag: the winner drives on
    through its cool-down, and by the end the car classified last has driven the furthest."""
    track = get_track("oval")
    res = run_race(track, get_car("gt3"), [Entry("builtin_ai")] * 3, laps=2, record=True, seed=1)
    return track, res


def test_after_the_flag_the_board_keeps_the_finishing_order_and_no_lap_past_the_race(two_laps):
    track, res = two_laps
    trace, cars = res.trace, res.cars.sort_values("place")
    winner_grid = int(cars["grid"].iloc[0])
    flag = int((trace["laps"][:, winner_grid - 1] >= 2).argmax())
    last = len(trace["x"]) - 1
    assert np.argmax(trace["distance"][last]) != winner_grid - 1  # distance alone would head the board wrongly
    scene = _Scene(track, trace, ["alpha", "beta", "gamma"], "leader", res.gap_s, (4.6, 2.0), laps=2)
    redrawn = lambda t: -(-t // BOARD_EVERY_STEPS) * BOARD_EVERY_STEPS  # noqa: E731  (the board's next redraw)
    for t in sorted({redrawn(flag), redrawn(flag + 1), redrawn((flag + last) // 2), last}):
        scene.frame(t)
        rows = [line.split() for line in scene.rows.get_text().splitlines()[1:]]
        assert rows[0][1] == str(winner_grid) and rows[0][3] == "winner" and rows[0][4] == "fin", (t, rows)
        assert all(r[4] == "fin" or int(r[4]) <= 2 for r in rows), (t, rows)
        assert "lap 3" not in scene.clock.get_text() and "finish" in scene.clock.get_text()
    # At the end the board is the classification: every car flagged, in its place.
    assert [r[1] for r in rows] == [str(g) for g in cars["grid"]] and all(r[4] == "fin" for r in rows)
    gaps = [float(r[3].strip("+s")) for r in rows[1:]]
    want = (cars["total_time_s"].iloc[1:] - cars["total_time_s"].iloc[0]).to_numpy()
    assert np.allclose(gaps, want, atol=0.11)  # the gaps at the line, to the trace's 0.1 s step
    # Before the flag, no car's lap counter reads past the race's laps either.
    scene.frame(redrawn(flag) - BOARD_EVERY_STEPS)
    laps_shown = [line.split()[4] for line in scene.rows.get_text().splitlines()[1:]]
    assert all(lap.isdigit() and 1 <= int(lap) <= 2 for lap in laps_shown)
    assert "lap 2/2" in scene.clock.get_text()
