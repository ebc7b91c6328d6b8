"""Race videos people can watch: MP4 (through imageio-ffmpeg's own ffmpeg) or GIF.

Each frame shows the cars as rectangles at their real size and heading, coloured per entry and
numbered by grid slot; a leaderboard (order, gap to the leader, lap, last lap time); a
whole-track inset with every car on it; and the race clock. The camera follows the leader, a
chosen car, or shows the whole track. Frames are drawn by updating one matplotlib figure's
artists, so a frame costs one canvas draw.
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
    last_lap``: ``[steps, cars]``) as ``fmt`` to ``path``, one frame per ``every`` steps."""
    if fmt not in FORMATS[:2]:
        raise ValueError(f"video format must be one of {', '.join(FORMATS[:2])}")
    t0 = time.perf_counter()
    scene = _Scene(track, trace, labels, follow, gap_s, car_size_m)
    steps = range(0, len(trace["x"]), max(1, every))
    frames = (scene.frame(t) for t in steps)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    count = _write_mp4(path, frames, fps) if fmt == "mp4" else _write_gif(path, frames, fps)
    plt.close(scene.fig)
    plt.close(scene.board_fig)
    return RenderStats(path, count, time.perf_counter() - t0)


def _write_mp4(path: Path, frames, fps: int) -> int:
    import imageio_ffmpeg

    writer = imageio_ffmpeg.write_frames(str(path), SIZE_PX, fps=fps, codec="libx264", pix_fmt_out="yuv420p",
                                         macro_block_size=2, quality=6)
    writer.send(None)
    count = 0
    try:
        for rgb in frames:
            writer.send(np.ascontiguousarray(rgb))
            count += 1
    finally:
        writer.close()
    return count


def _write_gif(path: Path, frames, fps: int) -> int:
    from PIL import Image

    images = [Image.fromarray(rgb).convert("P", palette=Image.Palette.ADAPTIVE, colors=64) for rgb in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return len(images)


class _Scene:
    """One figure whose artists are moved from frame to frame."""

    def __init__(self, track: Track, trace: dict[str, np.ndarray], labels: list[str], follow: str | int,
                 gap_s: np.ndarray | None, car_size_m: tuple[float, float]):
        self.track, self.trace, self.labels, self.follow, self.gap_s = track, trace, labels, follow, gap_s
        n = len(labels)
        names = list(dict.fromkeys(labels))
        self.colours = [plt.cm.tab10(names.index(lab) % 10) for lab in labels]
        length, width = car_size_m
        self.corners = np.array([[length / 2, width / 2], [length / 2, -width / 2],
                                 [-length / 2, -width / 2], [-length / 2, width / 2]])
        w, h = SIZE_PX
        self.fig = plt.figure(figsize=(w / 100, h / 100), dpi=100)
        self.ax = self.fig.add_axes([0.0, 0.0, 0.68, 1.0])
        self.inset = self.fig.add_axes([0.70, 0.02, 0.29, 0.40])
        for ax in (self.ax, self.inset):
            ax.set_xticks([])
            ax.set_yticks([])
        # The leaderboard is its own small figure, redrawn twice a second and pasted in: its
        # glyphs would otherwise cost most of every frame.
        self.board_fig = plt.figure(figsize=(BOARD_PX[0] / 100, BOARD_PX[1] / 100), dpi=100)
        self.board = self.board_fig.add_axes([0.0, 0.0, 1.0, 1.0])
        self.board.axis("off")
        self._board_rgb: np.ndarray | None = None
        self._draw_track(self.ax, lw=1.0)
        self._draw_track(self.inset, lw=0.5)
        self.ax.set_aspect("equal")
        self.inset.set_aspect("equal")
        self.cars = [self.ax.add_patch(Polygon(self.corners, closed=True, fc=self.colours[k], ec="black", lw=0.6, zorder=4))
                     for k in range(n)]
        self.numbers = [self.ax.text(0, 0, str(k + 1), fontsize=8, ha="center", va="bottom", zorder=5, weight="bold",
                                     bbox={"fc": "white", "ec": self.colours[k], "pad": 1.0, "alpha": 0.85})
                        for k in range(n)]
        self.dots = self.inset.scatter(np.zeros(n), np.zeros(n), s=10, c=self.colours, zorder=3)
        self.clock = self.ax.text(0.02, 0.97, "", transform=self.ax.transAxes, fontsize=11, va="top", weight="bold",
                                  bbox={"fc": "white", "ec": "0.6", "alpha": 0.85})
        self.rows = self.board.text(0.02, 0.98, "", transform=self.board.transAxes, fontsize=7.5, va="top",
                                    family="monospace")
        xs, ys = track.x, track.y
        pad = 30.0
        self.extent = (xs.min() - pad, xs.max() + pad, ys.min() - pad, ys.max() + pad)
        self.inset.set_xlim(*self.extent[:2])
        self.inset.set_ylim(*self.extent[2:])

    def _draw_track(self, ax, lw: float) -> None:
        left, right = self.track.edges()
        for edge in (left, right):
            closed = np.vstack([edge, edge[:1]])
            ax.plot(closed[:, 0], closed[:, 1], color="0.25", lw=lw)
        ax.set_facecolor("#dfe8d8")

    def frame(self, t: int) -> np.ndarray:
        x, y, yaw = self.trace["x"][t], self.trace["y"][t], self.trace["yaw"][t]
        c, s = np.cos(yaw), np.sin(yaw)
        for k, patch in enumerate(self.cars):
            px, py = rotate(self.corners[:, 0], self.corners[:, 1], c[k], s[k])
            patch.set_xy(np.column_stack([px + x[k], py + y[k]]))
            self.numbers[k].set_position((x[k], y[k] + 3.5))  # above its car
        self.dots.set_offsets(np.column_stack([x, y]))
        order = self._order(t)
        self._camera(t, x, y, order)
        laps = self.trace.get("laps")
        lap_now = int(laps[t][order[0]]) + 1 if laps is not None else None
        self.clock.set_text(f"{t * STEP_DT:6.1f} s" + (f"   lap {lap_now}" if lap_now else ""))
        if self._board_rgb is None or t % BOARD_EVERY_STEPS == 0:
            self.rows.set_text(self._leaderboard(t, order))
            self.board_fig.canvas.draw()
            self._board_rgb = np.asarray(self.board_fig.canvas.buffer_rgba())[:, :, :3].copy()
        self.fig.canvas.draw()
        rgb = np.asarray(self.fig.canvas.buffer_rgba())[:, :, :3].copy()
        y0, x0 = BOARD_AT_PX
        rgb[y0:y0 + BOARD_PX[1], x0:x0 + BOARD_PX[0]] = self._board_rgb
        return rgb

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
        lines = [" P  #  car            gap    lap  last lap"]
        laps, last = self.trace.get("laps"), self.trace.get("last_lap")
        for place, k in enumerate(order, 1):
            gap = "leader" if place == 1 else (f"+{self.gap_s[t][k]:.1f}s" if self.gap_s is not None else "")
            lap = f"{int(laps[t][k]) + 1:>3}" if laps is not None else "  -"
            lt = last[t][k] if last is not None else np.nan
            last_txt = f"{lt:7.2f}" if np.isfinite(lt) else "      -"
            lines.append(f"{place:>2} {k + 1:>2}  {self.labels[k][:12]:<12} {gap:>7} {lap} {last_txt}")
        return "\n".join(lines)
