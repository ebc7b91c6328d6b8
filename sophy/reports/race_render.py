"""Race videos people can watch: MP4 (through imageio-ffmpeg's own ffmpeg) or GIF.

A video opens on a title card (the track, the car, the laps and the entries on the grid) and
ends on the classification, held for its last ``CLASSIFICATION_S`` (places after the stewards'
penalties, gaps, best laps, penalties). Between them each frame shows the track (tarmac, white
track limits, red and white kerbs on the curves, the start line and the racing line, faint) and
the cars as rectangles at their real size and heading, coloured per entry and numbered by grid
slot; a leaderboard (order, gap to the leader, lap, last lap time, the stewards' penalty seconds
and warnings so far) whose font is sized so every column fits the frame at any number of cars;
a whole-track inset with every car on it; and the race clock. The camera follows the leader, a
chosen car, or shows the whole track. A frame is one matplotlib canvas draw of the main view
(the track and the cars, their polygons moved in place); what changes slowly or not at all is
drawn once and pasted: the inset's track (its dots are stamped in), each car's number tag, the
clock, and the leaderboard (redrawn twice a second). Text is the slow part of a draw.
"""

from __future__ import annotations

import dataclasses
import itertools
import re
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from sophy.sim.dynamics import rotate  # noqa: E402
from sophy.sim.kernel import STEP_DT  # noqa: E402
from sophy.sim.track import Track  # noqa: E402

FORMATS = ("mp4", "gif", "none")
SIZE_PX = (960, 540)
MAIN_W_PX = 620  # the main view's width; the panel on its right holds the leaderboard and the inset
VIEW_HALF_M = 55.0  # half the height of the following camera's view
BOARD_AT_PX = (8, 630)  # the leaderboard's top left (row, column)...
BOARD_MAX_PX = (322, 318)  # ...and the most room it may take (width, height)
BOARD_EVERY_STEPS = 5  # the leaderboard is redrawn every 0.5 s of race
BOARD_FONT_PX = (11, 10, 9, 8, 7)  # the leaderboard's font sizes, largest first: the largest that fits
NAME_CHARS = 9  # an entry's name on the leaderboard
INSET_PX = (322, 200)  # the whole-track inset's size, and where it sits (row, column of its top left)
INSET_AT_PX = (332, 630)
DOT_PX = 3  # half the side of a car's square in the inset
TITLE_S = 2.5  # the title card's time on screen
CLASSIFICATION_S = 3.0  # the classification's, at the end
KERB_CURVATURE = 1 / 250.0  # kerbs where the centre line turns tighter than this (1/m)...
KERB_M = (1.0, 3.0)  # ...this wide, in stripes this long
GRASS, TARMAC, LIMITS, KERB_RED, LINE = "#7ea56a", "#55585c", "#f4f4f4", "#d33a2c", "#ffe36e"
CARD_BG, CARD_INK, CARD_DIM = (24, 28, 36), (240, 240, 240), (150, 158, 170)


@dataclasses.dataclass(frozen=True)
class RenderStats:
    path: Path
    frames: int
    seconds: float  # wall time spent rendering and encoding

    @property
    def frames_per_s(self) -> float:
        return self.frames / max(self.seconds, 1e-9)


def parse_follow(text: str, n_cars: int) -> str | int:
    """``leader``, ``all`` or a grid number 1..n (the car the camera follows)."""
    if text in ("leader", "all"):
        return text
    if text.isdigit() and 1 <= int(text) <= n_cars:
        return int(text)
    raise ValueError(f"follow must be 'leader', 'all' or a car number 1..{n_cars}, got {text!r}")


def render_race(track: Track, trace: dict[str, np.ndarray], labels: list[str], path: Path, fmt: str = "mp4",
                follow: str | int = "leader", every: int = 1, fps: int = 10, gap_s: np.ndarray | None = None,
                car_size_m: tuple[float, float] = (4.6, 2.0), line_m: np.ndarray | None = None,
                title: dict | None = None, results=None) -> RenderStats:
    """Write the race in ``trace`` (``x, y, yaw`` and, for the leaderboard, ``distance, laps,
    last_lap, penalty_s, warnings``: ``[steps, cars]``) as ``fmt`` to ``path``, one frame per
    ``every`` steps. ``line_m``: the racing line's offset per track point, drawn faint.
    ``title`` (``track``, ``car``, ``laps``: what the title card names) opens the video on its
    card; ``results`` (a race's result table: ``place, grid, entry, finished, total_time_s,
    best_lap_s, penalty_s, distance_driven_m``) ends it on the classification."""
    if fmt not in FORMATS[:2]:
        raise ValueError(f"video format must be one of {', '.join(FORMATS[:2])}")
    t0 = time.perf_counter()
    scene = _Scene(track, trace, labels, follow, gap_s, car_size_m, line_m, laps=(title or {}).get("laps"))
    steps = range(0, len(trace["x"]), max(1, every))
    opening = [title_card(title, labels)] * int(round(TITLE_S * fps)) if title is not None else []
    closing = [classification_card(results, labels, track.name)] * int(round(CLASSIFICATION_S * fps)) \
        if results is not None else []
    frames = itertools.chain(opening, (scene.frame_rgba(t) for t in steps), closing)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "mp4":
        count = _write_mp4(path, frames, fps)
    else:
        count = _write_gif(path, frames, fps, palette_from=[scene.frame_rgba(0)] + opening[:1] + closing[:1])
    plt.close(scene.fig)
    return RenderStats(path, count, time.perf_counter() - t0)


def render_still(track: Track, trace: dict[str, np.ndarray], labels: list[str], path: Path, at_s: float,
                 follow: str | int = "leader", gap_s: np.ndarray | None = None,
                 car_size_m: tuple[float, float] = (4.6, 2.0), line_m: np.ndarray | None = None,
                 laps: int | None = None) -> Path:
    """One frame of the race, ``at_s`` into it (the last step if the race is shorter), as a PNG;
    ``laps``: the race's, so that finishers show as finished."""
    from PIL import Image

    scene = _Scene(track, trace, labels, follow, gap_s, car_size_m, line_m, laps=laps)
    t = min(max(int(round(at_s / STEP_DT)) - 1, 0), len(trace["x"]) - 1)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(scene.frame(t)).save(path)
    plt.close(scene.fig)
    return path


def _write_mp4(path: Path, frames, fps: int) -> int:
    import imageio_ffmpeg

    # x264's veryfast preset: the same file size as its default here, in half the encoding time.
    writer = imageio_ffmpeg.write_frames(str(path), SIZE_PX, fps=fps, codec="libx264", pix_fmt_in="rgba",
                                         pix_fmt_out="yuv420p", macro_block_size=2, quality=6,
                                         output_params=["-preset", "veryfast"])
    writer.send(None)
    count = 0
    try:
        for rgba in frames:
            writer.send(np.ascontiguousarray(rgba))
            count += 1
    finally:
        writer.close()
    return count


def _write_gif(path: Path, frames, fps: int, palette_from: list[np.ndarray]) -> int:
    """A GIF with one 64-colour palette, taken from ``palette_from`` (a race frame, which has
    every car, its tag and its swatch on it, and the cards), streamed frame by frame."""
    from PIL import Image

    sample = Image.fromarray(np.concatenate([np.asarray(f)[:, :, :3] for f in palette_from], axis=0), "RGB")
    palette = sample.quantize(colors=64, method=Image.Quantize.MEDIANCUT)
    frames = iter(frames)
    count = 0

    def convert(rgba):
        nonlocal count
        count += 1
        return Image.fromarray(np.asarray(rgba)[:, :, :3], "RGB").quantize(palette=palette, dither=Image.Dither.NONE)

    first = convert(next(frames))
    first.save(path, save_all=True, append_images=(convert(f) for f in frames), duration=int(1000 / fps), loop=0)
    return count


def short_name(label: str, width: int = NAME_CHARS) -> str:
    """An entry's name that fits a leaderboard column: ``AI`` for the built-in AI, a checkpoint's
    epoch (``ep14``) or its MLflow alias (``champion``), else the last part of its path, cut."""
    name = str(label).split("@")[-1] if str(label).startswith("models:/") else str(label)
    if name in ("builtin_ai", "ai"):
        return "AI"
    parts = [p for p in re.split(r"[\\/]", name) if p and p not in ("checkpoint.pt", "latest", "checkpoints")]
    name = (parts[-1] if parts else name).removesuffix(".pt")
    epoch = re.fullmatch(r"epoch_0*(\d+)", name)
    if epoch:
        name = f"ep{epoch.group(1)}"
    return name if len(name) <= width else name[: width - 1] + "~"


def _lap_text(seconds: float) -> str:
    """A lap or race time as ``m:ss.ss`` (``ss.ss`` under a minute), ``-`` when there is none."""
    if not np.isfinite(seconds):
        return "-"
    minutes, rest = divmod(float(seconds), 60.0)
    return f"{int(minutes)}:{rest:05.2f}" if minutes else f"{rest:.2f}"


class Board:
    """The leaderboard's text and its font: the largest of ``BOARD_FONT_PX`` at which a full
    table of ``n_cars`` rows, every column at its widest, fits ``BOARD_MAX_PX``."""

    HEADER = f"{'P':>2} {'#':>2} {'driver':<{NAME_CHARS}} {'gap':>7} {'lap':>3} {'last':>7} {'pen':>4} {'w':>2}"
    SWATCH_PX = 18  # the colour square left of each row

    def __init__(self, n_cars: int):
        widest = f"{20:>2} {20:>2} {'W' * NAME_CHARS} {'+999.9s':>7} {99:>3} {'9:59.99':>7} {'99s':>4} {9:>2}"
        self.text = _Text("DejaVu Sans Mono", BOARD_FONT_PX[-1], weight="normal")
        for size in BOARD_FONT_PX:
            self.text = _Text("DejaVu Sans Mono", size, weight="normal")
            self.size_px = self.text.box_px("\n".join([self.HEADER] + [widest] * n_cars), left=self.SWATCH_PX)
            if self.size_px[0] <= BOARD_MAX_PX[0] and self.size_px[1] <= BOARD_MAX_PX[1]:
                break

    @property
    def fits(self) -> bool:
        return self.size_px[0] <= BOARD_MAX_PX[0] and self.size_px[1] <= BOARD_MAX_PX[1]

    def row(self, place: int, number: int, name: str, gap: str, lap: str, last: str, pen: str, warn: str) -> str:
        return f"{place:>2} {number:>2} {name:<{NAME_CHARS}} {gap:>7} {lap:>3} {last:>7} {pen:>4} {warn:>2}"


class _Scene:
    """One figure whose artists are moved from frame to frame.

    ``laps`` (the race's) ends each car's race where the trace's lap count reaches it: from then
    on the car is a finisher. Finishers head the order in the order they took the flag (cars
    drive on through the cool-down, so the distance alone would re-order them), show ``fin`` for
    their lap and their gap to the winner at the line, and no lap counter reads past ``laps``.
    """

    def __init__(self, track: Track, trace: dict[str, np.ndarray], labels: list[str], follow: str | int,
                 gap_s: np.ndarray | None, car_size_m: tuple[float, float], line_m: np.ndarray | None = None,
                 laps: int | None = None):
        self.track, self.trace, self.labels, self.follow, self.gap_s = track, trace, labels, follow, gap_s
        self.race_laps = int(laps) if laps else None
        self.finish_step = finish_steps(trace.get("laps"), self.race_laps, len(labels))
        self.names = [short_name(label) for label in labels]
        n = len(labels)
        palette = plt.cm.tab10 if n <= 10 else plt.cm.tab20
        self.colours = [palette(k % palette.N) for k in range(n)]  # one colour per car
        length, width = car_size_m
        self.corners = np.array([[length / 2, width / 2], [length / 2, -width / 2],
                                 [-length / 2, -width / 2], [-length / 2, width / 2]])
        w, h = SIZE_PX
        self.fig = plt.figure(figsize=(w / 100, h / 100), dpi=100, facecolor="#e9ecef")
        self.ax = self.fig.add_axes([0.0, 0.0, MAIN_W_PX / w, 1.0])
        _bare(self.ax)
        self._board_rgb: np.ndarray | None = None
        self._draw_track(self.ax, line_m)
        self.ax.set_aspect("equal")
        self.cars = [self.ax.add_patch(Polygon(self.corners, closed=True, fc=self.colours[k], ec="black", lw=0.6, zorder=4))
                     for k in range(n)]
        self.tags = [_tag_sprite(str(k + 1), self.colours[k]) for k in range(n)]
        self._rgb255 = [(np.array(col[:3]) * 255).round().astype(np.uint8) for col in self.colours]
        self.clock = _Text("DejaVu Sans", 15)
        self.board = Board(n)
        self.rows = self.board.text
        xs, ys = track.x, track.y
        pad = 30.0
        self.extent = (xs.min() - pad, xs.max() + pad, ys.min() - pad, ys.max() + pad)
        self._inset_rgb, self._inset_px = self._draw_inset()

    def _draw_inset(self) -> tuple[np.ndarray, object]:
        """The whole track once, as an image, and the map from world (x, y) to its pixels."""
        fig = plt.figure(figsize=(INSET_PX[0] / 100, INSET_PX[1] / 100), dpi=100, facecolor="#f7f7f2")
        ax = fig.add_axes([0.0, 0.0, 1.0, 1.0])
        _bare(ax)
        ax.set_facecolor("#f7f7f2")
        centre = self.track.lateral_xy(np.zeros(self.track.n_points))
        closed = np.vstack([centre, centre[:1]])
        ax.plot(closed[:, 0], closed[:, 1], color=TARMAC, lw=3.0, solid_capstyle="round")
        ax.plot(centre[0, 0], centre[0, 1], "s", color="black", ms=3)  # the start line
        ax.set_aspect("equal")
        ax.set_xlim(*self.extent[:2])
        ax.set_ylim(*self.extent[2:])
        fig.canvas.draw()
        rgb = np.asarray(fig.canvas.buffer_rgba())[:, :, :3].copy()
        transform = ax.transData.frozen()
        plt.close(fig)
        return rgb, transform

    def _draw_track(self, ax, line_m: np.ndarray | None) -> None:
        """Grass, the tarmac as one quad per track segment, kerbs on the curves, white limits,
        the start line, and the racing line, faint. Each frame draws only the pieces in view
        (:meth:`_cull`): a whole lap of quads is most of a frame's time."""
        from matplotlib.collections import PolyCollection
        from matplotlib.colors import to_rgba_array

        tr = self.track
        left, right = tr.edges()
        nxt = np.roll(np.arange(tr.n_points), -1)
        self._pieces: list[tuple[object, np.ndarray, np.ndarray]] = []  # (artist, its quads, their centres)

        def add(quads: np.ndarray, colours) -> None:
            rgba = to_rgba_array(colours)
            art = ax.add_collection(PolyCollection(quads, facecolors=rgba, edgecolors=rgba, linewidths=0.3,
                                                   antialiased=False, zorder=1 if len(self._pieces) == 0 else 2))
            self._pieces.append((art, quads, rgba, quads.mean(axis=1)))

        add(np.stack([left, left[nxt], right[nxt], right], axis=1), np.full(tr.n_points, TARMAC))
        kerb = np.flatnonzero(np.abs(tr.curvature) > KERB_CURVATURE)
        stripe = (tr.s // KERB_M[1]).astype(int) % 2 == 0
        for edge, inward in ((left, tr.width_left - KERB_M[0]), (right, -(tr.width_right - KERB_M[0]))):
            inner = tr.lateral_xy(inward)
            if kerb.size:
                add(np.stack([edge[kerb], edge[nxt[kerb]], inner[nxt[kerb]], inner[kerb]], axis=1),
                    np.where(stripe[kerb], KERB_RED, "white"))
        self._lines = []  # (artist, its points)
        for edge, colour, lw, alpha in ((left, LIMITS, 1.6, 1.0), (right, LIMITS, 1.6, 1.0)) + (
                ((tr.lateral_xy(line_m), LINE, 1.0, 0.45),) if line_m is not None else ()):
            closed = np.vstack([edge, edge[:1]])
            (art,) = ax.plot(closed[:, 0], closed[:, 1], color=colour, lw=lw, alpha=alpha, zorder=2)
            self._lines.append((art, closed))
        ax.plot([left[0, 0], right[0, 0]], [left[0, 1], right[0, 1]], color="white", lw=3.0, zorder=2)
        ax.plot([left[0, 0], right[0, 0]], [left[0, 1], right[0, 1]], color="black", lw=3.0, ls=(0, (1, 1)), zorder=2)
        ax.set_facecolor(GRASS)

    def _cull(self, x0: float, x1: float, y0: float, y1: float, margin: float = 30.0) -> None:
        """Hand each track artist only its pieces within ``margin`` of the view."""
        for art, quads, colours, centre in self._pieces:
            keep = (centre[:, 0] > x0 - margin) & (centre[:, 0] < x1 + margin) & \
                   (centre[:, 1] > y0 - margin) & (centre[:, 1] < y1 + margin)
            art.set_verts(quads[keep])
            art.set_facecolor(colours[keep])
            art.set_edgecolor(colours[keep])
        for art, pts in self._lines:
            out = (pts[:, 0] < x0 - margin) | (pts[:, 0] > x1 + margin) | (pts[:, 1] < y0 - margin) | (pts[:, 1] > y1 + margin)
            art.set_data(np.where(out, np.nan, pts[:, 0]), np.where(out, np.nan, pts[:, 1]))

    def frame(self, t: int) -> np.ndarray:
        """The picture at step ``t``, ``[height, width, 3]`` (a view of :meth:`frame_rgba`)."""
        return self.frame_rgba(t)[:, :, :3]

    def frame_rgba(self, t: int) -> np.ndarray:
        x, y, yaw = self.trace["x"][t], self.trace["y"][t], self.trace["yaw"][t]
        c, s = np.cos(yaw), np.sin(yaw)
        for k, patch in enumerate(self.cars):
            px, py = rotate(self.corners[:, 0], self.corners[:, 1], c[k], s[k])
            patch.set_xy(np.column_stack([px + x[k], py + y[k]]))
        order = self._order(t)
        self._camera(t, x, y, order)
        self.clock.set_text(f"{t * STEP_DT:6.1f} s" + self._clock_lap(t, order[0]))
        if self._board_rgb is None or t % BOARD_EVERY_STEPS == 0 or t == len(self.trace["x"]) - 1:
            self.rows.set_text(self._leaderboard(t, order))
            self._board_rgb = self.rows.image(self.board.size_px, border=True,
                                              swatches=[None] + [self._rgb255[k] for k in order])
        self.fig.canvas.draw()
        rgba = np.array(self.fig.canvas.buffer_rgba())  # contiguous: one memcpy
        rgb = rgba[:, :, :3]
        clock = self.clock.image(None)
        rgb[10:10 + clock.shape[0], 10:10 + clock.shape[1]] = clock
        tips = self.ax.transData.transform(np.column_stack([x, y + 3.5]))  # each tag sits above its car
        for k in order[::-1]:  # the leader's tag on top
            _stamp(rgb, self.tags[k], SIZE_PX[1] - tips[k, 1], tips[k, 0], right=MAIN_W_PX)
        y0, x0 = BOARD_AT_PX
        bh, bw = self._board_rgb.shape[:2]
        rgb[y0:y0 + bh, x0:x0 + bw] = self._board_rgb
        rgb[INSET_AT_PX[0]:INSET_AT_PX[0] + INSET_PX[1], INSET_AT_PX[1]:INSET_AT_PX[1] + INSET_PX[0]] = self._inset(t, order)
        return rgba

    def _inset(self, t: int, order: np.ndarray) -> np.ndarray:
        """The whole-track image with a square per car (the leader's on top)."""
        img = self._inset_rgb.copy()
        dots = self._inset_px.transform(np.column_stack([self.trace["x"][t], self.trace["y"][t]]))
        h = img.shape[0]
        for k in order[::-1]:
            col, row = int(round(dots[k, 0])), int(round(h - dots[k, 1]))
            img[max(row - DOT_PX, 0):max(row + DOT_PX + 1, 0), max(col - DOT_PX, 0):max(col + DOT_PX + 1, 0)] = \
                self._rgb255[k]
        return img

    def _finished(self, t: int) -> np.ndarray:
        return self.finish_step <= t

    def _clock_lap(self, t: int, leader: int) -> str:
        laps = self.trace.get("laps")
        if laps is None:
            return ""
        if self._finished(t).any():
            return "   finish"
        lap = int(laps[t][leader]) + 1
        return f"   lap {min(lap, self.race_laps)}/{self.race_laps}" if self.race_laps else f"   lap {lap}"

    def _order(self, t: int) -> np.ndarray:
        """Finishers by the step they took the flag (the one further on first within a step),
        then the cars still racing by distance."""
        dist = self.trace.get("distance")
        if dist is None:
            return np.arange(len(self.labels))
        done = self._finished(t)
        finishers, racing = np.flatnonzero(done), np.flatnonzero(~done)
        at_flag = dist[self.finish_step[finishers], finishers]  # each finisher's distance at its flag
        finishers = finishers[np.lexsort((-at_flag, self.finish_step[finishers]))]
        return np.concatenate([finishers, racing[np.argsort(-dist[t][racing], kind="stable")]])

    def _camera(self, t: int, x: np.ndarray, y: np.ndarray, order: np.ndarray) -> None:
        aspect = MAIN_W_PX / SIZE_PX[1]  # the main view's width over its height
        if self.follow == "all":
            x0, x1, y0, y1 = self.extent
            cx, cy, half = (x0 + x1) / 2, (y0 + y1) / 2, max((x1 - x0) / aspect, y1 - y0) / 2
        else:
            k = order[0] if self.follow == "leader" else int(self.follow) - 1
            cx, cy, half = float(x[k]), float(y[k]), VIEW_HALF_M
        self.ax.set_xlim(cx - half * aspect, cx + half * aspect)
        self.ax.set_ylim(cy - half, cy + half)
        self._cull(cx - half * aspect, cx + half * aspect, cy - half, cy + half)

    def _leaderboard(self, t: int, order: np.ndarray) -> str:
        lines = [Board.HEADER]
        laps, last = self.trace.get("laps"), self.trace.get("last_lap")
        pen, warn = self.trace.get("penalty_s"), self.trace.get("warnings")
        done = self._finished(t)
        for place, k in enumerate(order, 1):
            lap = "fin" if done[k] else "-" if laps is None else str(min(int(laps[t][k]) + 1, self.race_laps or 10**6))
            if done[k]:  # the gap to the winner at the line, to the trace's step
                flag_gap = (self.finish_step[k] - self.finish_step[order[0]]) * STEP_DT
                gap = "winner" if place == 1 else f"+{min(flag_gap, 999.9):.1f}s"
            elif done.any():  # still racing after the winner's flag: at least the time since it
                gap = f"+{min((t - self.finish_step[order[0]]) * STEP_DT, 999.9):.1f}s"
            else:
                gap = "leader" if place == 1 else (f"+{min(self.gap_s[t][k], 999.9):.1f}s" if self.gap_s is not None else "")
            lt = last[t][k] if last is not None else np.nan
            p = float(pen[t][k]) if pen is not None else 0.0
            w = int(warn[t][k]) if warn is not None else 0
            lines.append(self.board.row(place, k + 1, self.names[k], gap, lap, _lap_text(lt),
                                        f"{p:.0f}s" if p > 0 else "", str(w) if w else ""))
        return "\n".join(lines)


def finish_steps(laps: np.ndarray | None, race_laps: int | None, n_cars: int) -> np.ndarray:
    """Each car's step of the flag: the first where its lap count reaches ``race_laps``
    (``[cars]``; a step past the trace for a car that never does, and for every car when the
    race's laps or the lap counts are not known)."""
    never = np.full(n_cars, np.iinfo(np.int64).max // 2, np.int64)
    if laps is None or not race_laps:
        return never
    laps = np.asarray(laps)
    reached = laps >= race_laps
    return np.where(reached.any(axis=0), reached.argmax(axis=0), never)


def _card(lines: list[tuple[str, int, tuple]], top: int = 40) -> np.ndarray:
    """A full frame of text lines (text, size, colour) on the card background, RGBA."""
    from matplotlib import font_manager
    from PIL import Image, ImageDraw, ImageFont

    img = Image.new("RGBA", SIZE_PX, CARD_BG + (255,))
    draw = ImageDraw.Draw(img)
    y = top
    for text, size, colour in lines:
        bold = size >= 20
        family = "DejaVu Sans" if bold else "DejaVu Sans Mono"
        path = font_manager.findfont(font_manager.FontProperties(family=family, weight="bold" if bold else "normal"))
        font = ImageFont.truetype(path, size)
        draw.text((48, y), text, fill=colour, font=font)
        y += int(size * 1.45)
    return np.asarray(img)


def title_card(title: dict, labels: list[str]) -> np.ndarray:
    """The opening card: the track, the car, the laps and the grid."""
    laps = title.get("laps")
    lines = [(str(title.get("track", "")).replace("_", " ").title(), 40, CARD_INK),
             (" · ".join(x for x in (str(title.get("car", "")),
                                      f"{laps} lap{'s' if laps != 1 else ''}" if laps else "",
                                      f"{len(labels)} cars") if x), 20, CARD_DIM),
             ("", 10, CARD_DIM), ("the grid", 14, CARD_DIM)]
    names = [f"{k + 1:>2}  {short_name(label, 14)}" for k, label in enumerate(labels)]
    half = (len(names) + 1) // 2 if len(names) > 10 else len(names)
    for k in range(half):
        right = names[k + half] if k + half < len(names) else ""
        lines.append((f"{names[k]:<22}{right}", 14 if len(names) <= 10 else 13, CARD_INK))
    return _card(lines)


def classification_card(results, labels: list[str], track_name: str) -> np.ndarray:
    """The closing card: places after penalties, the gap to the winner (time, or distance for
    a car that did not finish), best laps and penalties."""
    table = results.sort_values("place")
    finished = table[table["finished"]]
    win = float(finished["total_time_s"].min()) if len(finished) else np.nan
    size = 14 if len(table) <= 10 else 11
    lines = [("Classification", 30, CARD_INK), (f"{track_name.replace('_', ' ').title()}, after penalties", 16, CARD_DIM),
             ("", 6, CARD_DIM),
             (f"{'P':>2}  {'#':>2}  {'driver':<14} {'time / gap':>11}  {'best lap':>8}  {'penalties':>9}", size, CARD_DIM)]
    lead_m = float(table["distance_driven_m"].max()) if "distance_driven_m" in table else np.nan
    for row in table.itertuples():
        if row.finished:
            gap = _lap_text(row.total_time_s) if row.place == 1 else f"+{row.total_time_s - win:.2f}s"
        else:
            behind = lead_m - float(getattr(row, "distance_driven_m", np.nan))
            gap = f"DNF {behind:.0f} m" if np.isfinite(behind) else "DNF"
        pen = f"+{row.penalty_s:.0f} s" if row.penalty_s > 0 else ""
        name = short_name(labels[int(row.grid) - 1], 14)
        lines.append((f"{int(row.place):>2}  {int(row.grid):>2}  {name:<14} {gap:>11}  {_lap_text(row.best_lap_s):>8}  {pen:>9}",
                      size, CARD_INK))
    return _card(lines, top=28)


def _bare(ax) -> None:
    """No axes, ticks or frame (their text and lines would be drawn on every frame)."""
    ax.xaxis.set_visible(False)
    ax.yaxis.set_visible(False)
    for spine in ax.spines.values():
        spine.set_visible(False)


class _Text:
    """A block of text drawn with PIL into the frame: the clock, the leaderboard (a matplotlib
    text would cost more than the rest of the frame)."""

    def __init__(self, family: str, size: int, weight: str = "bold"):
        from matplotlib import font_manager
        from PIL import ImageFont

        path = font_manager.findfont(font_manager.FontProperties(family=family, weight=weight))
        self.font = ImageFont.truetype(path, size)
        self.text = ""

    def set_text(self, text: str) -> None:
        self.text = text

    def get_text(self) -> str:
        return self.text

    def box_px(self, text: str, left: int = 6) -> tuple[int, int]:
        """The (width, height) :meth:`image` needs for ``text``, margins included."""
        from PIL import Image, ImageDraw

        _, _, x1, y1 = ImageDraw.Draw(Image.new("RGB", (1, 1))).multiline_textbbox((left, 4), text, font=self.font,
                                                                                  spacing=4)
        return int(x1) + 6, int(y1) + 6

    def image(self, size: tuple[int, int] | None, border: bool = True, swatches: list | None = None) -> np.ndarray:
        """The text on white, RGB; ``size`` (w, h), or just large enough with a grey border;
        ``swatches``: an RGB colour (or None) per line, a square at its left."""
        from PIL import Image, ImageDraw

        left = 6 if swatches is None else 18
        if size is None:
            size = self.box_px(self.text, left)
        box = Image.new("RGB", size, "white")
        draw = ImageDraw.Draw(box)
        if border:
            draw.rectangle([0, 0, size[0] - 1, size[1] - 1], outline=(153, 153, 153))
        draw.multiline_text((left, 4), self.text, fill="black", font=self.font, spacing=4)
        if swatches is not None:
            line_h = draw.textbbox((0, 0), "A", font=self.font)[3] + 4  # PIL's own line pitch
            for row, colour in enumerate(swatches):
                if colour is not None:
                    top = 4 + row * line_h + 2
                    draw.rectangle([5, top, 13, top + 8], fill=tuple(int(v) for v in colour), outline="black")
        return np.asarray(box)


def _tag_sprite(text: str, colour) -> np.ndarray:
    """A car's number in a white box edged in its colour, as a cropped RGBA image."""
    fig = plt.figure(figsize=(0.6, 0.4), dpi=100)
    fig.patch.set_alpha(0.0)
    fig.text(0.5, 0.5, text, fontsize=8, ha="center", va="center", weight="bold",
             bbox={"fc": "white", "ec": colour, "pad": 1.0, "alpha": 0.85})
    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba()).copy()
    plt.close(fig)
    rows, cols = np.nonzero(rgba[:, :, 3])
    return rgba[rows.min():rows.max() + 1, cols.min():cols.max() + 1]


def _stamp(rgb: np.ndarray, sprite: np.ndarray, bottom: float, centre: float, right: int) -> None:
    """Alpha-blend ``sprite`` into ``rgb`` with its bottom centre at pixel (``bottom``, ``centre``),
    clipped to the columns left of ``right`` (the main view)."""
    h, w = sprite.shape[:2]
    r0, c0 = int(round(bottom)) - h, int(round(centre)) - w // 2
    r1, c1 = min(r0 + h, rgb.shape[0]), min(c0 + w, right)
    ra, ca = max(r0, 0), max(c0, 0)
    if ra >= r1 or ca >= c1:
        return
    part = sprite[ra - r0:r1 - r0, ca - c0:c1 - c0]
    alpha = part[:, :, 3:4] / 255.0
    view = rgb[ra:r1, ca:c1]
    view[:] = (part[:, :, :3] * alpha + view * (1.0 - alpha)).astype(np.uint8)
