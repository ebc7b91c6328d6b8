"""Race videos people can watch: MP4 (through imageio-ffmpeg's own ffmpeg) or GIF.

Each frame shows the cars as rectangles at their real size and heading, coloured per entry and
numbered by grid slot; a leaderboard (order, gap to the leader, lap, last lap time, the stewards'
penalty seconds and warnings so far); a
whole-track inset with every car on it; and the race clock. The camera follows the leader, a
chosen car, or shows the whole track. A frame is one matplotlib canvas draw of the main view
(the track and the cars, their polygons moved in place, and the clock); what changes slowly or
not at all is drawn once and pasted: the inset's track (its dots are stamped in), each car's
number tag, and the leaderboard (redrawn twice a second). Text is the slow part of a draw.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from sophy.sim.dynamics import STEP_DT, rotate  # noqa: E402
from sophy.sim.track import Track  # noqa: E402

FORMATS = ("mp4", "gif", "none")
SIZE_PX = (960, 540)
VIEW_HALF_M = 55.0  # half the height of the following camera's view
BOARD_PX = (278, 280)  # the leaderboard's size, and where it sits (row, column of its top left)
BOARD_AT_PX = (8, 676)
BOARD_EVERY_STEPS = 5  # the leaderboard is redrawn every 0.5 s of race
INSET_PX = (278, 216)  # the whole-track inset's size, and where it sits
INSET_AT_PX = (313, 672)
DOT_PX = 3  # half the side of a car's square in the inset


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
                car_size_m: tuple[float, float] = (4.6, 2.0)) -> RenderStats:
    """Write the race in ``trace`` (``x, y, yaw`` and, for the leaderboard, ``distance, laps,
    last_lap, penalty_s, warnings``: ``[steps, cars]``) as ``fmt`` to ``path``, one frame per ``every`` steps."""
    if fmt not in FORMATS[:2]:
        raise ValueError(f"video format must be one of {', '.join(FORMATS[:2])}")
    t0 = time.perf_counter()
    scene = _Scene(track, trace, labels, follow, gap_s, car_size_m)
    steps = range(0, len(trace["x"]), max(1, every))
    frames = (scene.frame_rgba(t) for t in steps)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    count = _write_mp4(path, frames, fps) if fmt == "mp4" else _write_gif(path, frames, fps)
    plt.close(scene.fig)
    return RenderStats(path, count, time.perf_counter() - t0)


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


def _write_gif(path: Path, frames, fps: int) -> int:
    """A GIF with one 64-colour palette, taken from the first frame (which has every car, its
    tag and its swatch on it), streamed frame by frame."""
    from PIL import Image

    frames = iter(frames)
    first = Image.fromarray(next(frames), "RGBA").convert("RGB")
    palette = first.quantize(colors=64, method=Image.Quantize.MEDIANCUT)
    count = 1

    def rest():
        nonlocal count
        for rgba in frames:
            count += 1
            yield Image.fromarray(rgba, "RGBA").convert("RGB").quantize(palette=palette, dither=Image.Dither.NONE)

    first.quantize(palette=palette, dither=Image.Dither.NONE).save(
        path, save_all=True, append_images=rest(), duration=int(1000 / fps), loop=0)
    return count


class _Scene:
    """One figure whose artists are moved from frame to frame."""

    def __init__(self, track: Track, trace: dict[str, np.ndarray], labels: list[str], follow: str | int,
                 gap_s: np.ndarray | None, car_size_m: tuple[float, float]):
        self.track, self.trace, self.labels, self.follow, self.gap_s = track, trace, labels, follow, gap_s
        n = len(labels)
        palette = plt.cm.tab10 if n <= 10 else plt.cm.tab20
        self.colours = [palette(k % palette.N) for k in range(n)]  # one colour per car
        length, width = car_size_m
        self.corners = np.array([[length / 2, width / 2], [length / 2, -width / 2],
                                 [-length / 2, -width / 2], [-length / 2, width / 2]])
        w, h = SIZE_PX
        self.fig = plt.figure(figsize=(w / 100, h / 100), dpi=100, facecolor="white")
        self.ax = self.fig.add_axes([0.0, 0.0, 0.68, 1.0])
        _bare(self.ax)
        self._board_rgb: np.ndarray | None = None
        self._draw_track(self.ax, lw=1.0)
        self.ax.set_aspect("equal")
        self.cars = [self.ax.add_patch(Polygon(self.corners, closed=True, fc=self.colours[k], ec="black", lw=0.6, zorder=4))
                     for k in range(n)]
        self.tags = [_tag_sprite(str(k + 1), self.colours[k]) for k in range(n)]
        self._rgb255 = [(np.array(col[:3]) * 255).round().astype(np.uint8) for col in self.colours]
        self.clock = _Text("DejaVu Sans", 15)
        self.rows = _Text("DejaVu Sans Mono", 10, weight="normal")
        xs, ys = track.x, track.y
        pad = 30.0
        self.extent = (xs.min() - pad, xs.max() + pad, ys.min() - pad, ys.max() + pad)
        self._inset_rgb, self._inset_px = self._draw_inset()

    def _draw_inset(self) -> tuple[np.ndarray, object]:
        """The whole track once, as an image, and the map from world (x, y) to its pixels."""
        fig = plt.figure(figsize=(INSET_PX[0] / 100, INSET_PX[1] / 100), dpi=100)
        ax = fig.add_axes([0.0, 0.0, 1.0, 1.0])
        _bare(ax)
        self._draw_track(ax, lw=0.5)
        ax.set_aspect("equal")
        ax.set_xlim(*self.extent[:2])
        ax.set_ylim(*self.extent[2:])
        fig.canvas.draw()
        rgb = np.asarray(fig.canvas.buffer_rgba())[:, :, :3].copy()
        transform = ax.transData.frozen()
        plt.close(fig)
        return rgb, transform

    def _draw_track(self, ax, lw: float) -> None:
        left, right = self.track.edges()
        for edge in (left, right):
            closed = np.vstack([edge, edge[:1]])
            ax.plot(closed[:, 0], closed[:, 1], color="0.25", lw=lw)
        ax.set_facecolor("#dfe8d8")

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
        laps = self.trace.get("laps")
        lap_now = int(laps[t][order[0]]) + 1 if laps is not None else None
        self.clock.set_text(f"{t * STEP_DT:6.1f} s" + (f"   lap {lap_now}" if lap_now else ""))
        if self._board_rgb is None or t % BOARD_EVERY_STEPS == 0:
            self.rows.set_text(self._leaderboard(t, order))
            self._board_rgb = self.rows.image(BOARD_PX, border=False, swatches=[None] + [self._rgb255[k] for k in order])
        self.fig.canvas.draw()
        rgba = np.array(self.fig.canvas.buffer_rgba())  # contiguous: one memcpy
        rgb = rgba[:, :, :3]
        clock = self.clock.image(None)
        rgb[10:10 + clock.shape[0], 10:10 + clock.shape[1]] = clock
        tips = self.ax.transData.transform(np.column_stack([x, y + 3.5]))  # each tag sits above its car
        for k in order[::-1]:  # the leader's tag on top
            _stamp(rgb, self.tags[k], SIZE_PX[1] - tips[k, 1], tips[k, 0], right=int(0.68 * SIZE_PX[0]))
        y0, x0 = BOARD_AT_PX
        rgb[y0:y0 + BOARD_PX[1], x0:x0 + BOARD_PX[0]] = self._board_rgb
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

    def _order(self, t: int) -> np.ndarray:
        dist = self.trace.get("distance")
        if dist is None:
            return np.arange(len(self.labels))
        return np.argsort(-dist[t], kind="stable")

    def _camera(self, t: int, x: np.ndarray, y: np.ndarray, order: np.ndarray) -> None:
        aspect = 0.68 * SIZE_PX[0] / SIZE_PX[1]  # the main view's width over its height
        if self.follow == "all":
            x0, x1, y0, y1 = self.extent
            cx, cy, half = (x0 + x1) / 2, (y0 + y1) / 2, max((x1 - x0) / aspect, y1 - y0) / 2
        else:
            k = order[0] if self.follow == "leader" else int(self.follow) - 1
            cx, cy, half = float(x[k]), float(y[k]), VIEW_HALF_M
        self.ax.set_xlim(cx - half * aspect, cx + half * aspect)
        self.ax.set_ylim(cy - half, cy + half)

    def _leaderboard(self, t: int, order: np.ndarray) -> str:
        lines = [" P  #  car          gap    lap  last lap pen w"]
        laps, last = self.trace.get("laps"), self.trace.get("last_lap")
        pen, warn = self.trace.get("penalty_s"), self.trace.get("warnings")
        for place, k in enumerate(order, 1):
            gap = "leader" if place == 1 else (f"+{self.gap_s[t][k]:.1f}s" if self.gap_s is not None else "")
            lap = f"{int(laps[t][k]) + 1:>3}" if laps is not None else "  -"
            lt = last[t][k] if last is not None else np.nan
            last_txt = f"{lt:7.2f}" if np.isfinite(lt) else "      -"
            p = float(pen[t][k]) if pen is not None else 0.0
            w = int(warn[t][k]) if warn is not None else 0
            steward = f"{f'{p:.0f}s' if p > 0 else '':>4}{w if w else '':>2}"
            lines.append(f"{place:>2} {k + 1:>2}  {self.labels[k][:10]:<10} {gap:>7} {lap} {last_txt}{steward}")
        return "\n".join(lines)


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

    def image(self, size: tuple[int, int] | None, border: bool = True, swatches: list | None = None) -> np.ndarray:
        """The text on white, RGB; ``size`` (w, h), or just large enough with a grey border;
        ``swatches``: an RGB colour (or None) per line, a square at its left."""
        from PIL import Image, ImageDraw

        if size is None:
            _, _, x1, y1 = ImageDraw.Draw(Image.new("RGB", (1, 1))).multiline_textbbox((0, 0), self.text, font=self.font)
            size = (x1 + 12, y1 + 10)
        box = Image.new("RGB", size, "white")
        draw = ImageDraw.Draw(box)
        if border:
            draw.rectangle([0, 0, size[0] - 1, size[1] - 1], outline=(153, 153, 153))
        left = 6 if swatches is None else 18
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
