"""Perception and action delays in 1/60 s frames, with optional network-delay jitter.

The policy acts every 6 frames (0.1 s). A perception delay ``d_p`` (the observation is ``d_p``
old when the policy decides) and an action delay ``d_a`` (the decision reaches the car ``d_a``
late) give the same control problem: the decision made from the state at frame ``t`` drives the
car from frame ``t + d_p + d_a`` on. sophy models both as one latency ``d = d_p + d_a`` frames
between the observation and the first frame driven by the decision, which reproduces the
paper's reaction-time experiment (perception delays of 100, 200 and 250 ms). With
``d = 6 q + r``, each step drives the decision of ``q + 1`` steps ago for its first ``r`` frames
and the decision of ``q`` steps ago for the rest.

Jitter: with probability ``jitter_prob`` per car and step, a network hiccup holds the old
decision for ``1..jitter_max_ms`` more (at most the whole step). Such steps are flagged
(``delayed``) so their transitions can be filtered, as the paper did for time-sensitive rewards.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sophy.core.errors import SophyInputError
from sophy.sim.kernel import FRAME_DT
from sophy.sim.world import FRAMES_PER_STEP

MAX_DELAY_MS = 250.0


@dataclass
class DelayConfig:
    perception_ms: float = 0.0
    action_ms: float = 0.0
    jitter_prob: float = 0.0
    jitter_max_ms: float = 100.0

    def __post_init__(self) -> None:
        for name in ("perception_ms", "action_ms"):
            v = getattr(self, name)
            if not 0.0 <= v <= MAX_DELAY_MS:
                raise SophyInputError(f"delay.{name} must be in 0..{MAX_DELAY_MS:g} ms, got {v}")
        if not 0.0 <= self.jitter_prob <= 1.0:
            raise SophyInputError(f"delay.jitter_prob must be in [0, 1], got {self.jitter_prob}")
        if self.jitter_max_ms < 0:
            raise SophyInputError("delay.jitter_max_ms must be >= 0")

    @property
    def frames(self) -> int:
        return int(round((self.perception_ms + self.action_ms) / 1000.0 / FRAME_DT))


class ActionDelay:
    """A per-car queue of decisions that yields what each frame of the next step drives."""

    def __init__(self, n_cars: int, config: DelayConfig, seed: int = 0):
        self.config = config
        self.n = n_cars
        q, self.r = divmod(config.frames, FRAMES_PER_STEP)
        self.q = q
        self.queue = np.zeros((q + 2, n_cars, 2))  # queue[-1] newest decision
        self.rng = np.random.default_rng(seed)
        self.jitter_frames = int(round(config.jitter_max_ms / 1000.0 / FRAME_DT))
        self.active = config.frames > 0 or config.jitter_prob > 0

    def reset(self, mask: np.ndarray) -> None:
        """Forget the queued decisions of the masked cars (they coast until theirs arrive)."""
        self.queue[:, np.asarray(mask, bool).reshape(self.n)] = 0.0

    def push(self, decisions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Queue this step's decisions; return (held, current, hold_frames, delayed flags)."""
        self.queue[:-1] = self.queue[1:]
        self.queue[-1] = np.asarray(decisions, np.float64).reshape(self.n, 2)
        current = self.queue[-1 - self.q].copy()
        held = self.queue[-2 - self.q].copy()
        hold = np.full(self.n, self.r)
        delayed = np.zeros(self.n, bool)
        if self.config.jitter_prob > 0 and self.jitter_frames > 0:
            delayed = self.rng.uniform(size=self.n) < self.config.jitter_prob
            extra = self.rng.integers(1, self.jitter_frames + 1, size=self.n)
            hold = np.where(delayed, np.minimum(hold + extra, FRAMES_PER_STEP), hold)
        return held, current, hold, delayed
