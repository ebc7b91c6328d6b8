"""A top-down RGB frame of one world: the track's edges and every car, drawn with numpy only."""

from __future__ import annotations

import numpy as np

from sophy.sim.track import Track
from sophy.sim.world import World

BACKGROUND = (34, 110, 40)
ASPHALT = (90, 90, 95)
EDGE = (235, 235, 235)
AGENT = (220, 30, 30)
OPPONENT = (40, 90, 230)


class TopDownRenderer:
    def __init__(self, track: Track, size: int = 480, margin_px: int = 12):
        self.size = size
        left, right = track.edges()
        pts = np.concatenate([left, right])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        self.scale = (size - 2 * margin_px) / float(np.max(hi - lo))
        self.origin = lo - (size / self.scale - (hi - lo)) / 2
        img = np.empty((size, size, 3), np.uint8)
        img[:] = BACKGROUND
        # Asphalt: sample points across the track width, then the two edge lines on top.
        for f in np.linspace(0.0, 1.0, 9):
            self._dots(img, left * (1 - f) + right * f, ASPHALT, 1)
        self._dots(img, left, EDGE, 0)
        self._dots(img, right, EDGE, 0)
        self.background = img

    def _pixels(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = (xy - self.origin) * self.scale
        col = np.clip(p[:, 0].astype(int), 0, self.size - 1)
        row = np.clip(self.size - 1 - p[:, 1].astype(int), 0, self.size - 1)
        return row, col

    def _dots(self, img: np.ndarray, xy: np.ndarray, colour, radius: int) -> None:
        row, col = self._pixels(xy)
        for dr in range(-radius, radius + 1):
            for dc in range(-radius, radius + 1):
                img[np.clip(row + dr, 0, self.size - 1), np.clip(col + dc, 0, self.size - 1)] = colour

    def frame(self, sim: World, index: int = 0, highlight: list[int] | None = None) -> np.ndarray:
        """``[size, size, 3]`` uint8: world ``index`` of ``sim``; ``highlight`` cars drawn red."""
        img = self.background.copy()
        c = sim.n_cars
        cars = index * c + np.arange(c)
        cars = cars[sim.active[cars]]
        xy = np.column_stack([sim.state.x[cars], sim.state.y[cars]])
        agent = np.isin(cars - index * c, highlight or [])
        if (~agent).any():
            self._dots(img, xy[~agent], OPPONENT, 2)
        if agent.any():
            self._dots(img, xy[agent], AGENT, 3)
        return img
