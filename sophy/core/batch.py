"""The transition batch that flows from replay to the learner (layer 0, shared by both)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class TransitionBatch(NamedTuple):
    """A batch of N-step transitions, as numpy arrays.

    ``reward``, ``done`` and ``discount`` are ``[B, 1]`` (never ``[B]``: a flat tensor broadcasts
    to ``[B, B]`` against ``[B, 1]`` log-probs). ``reward`` is the discounted N-step sum
    ``sum_i gamma^i r_{t+i}``; ``discount`` is ``gamma^k`` for the ``k`` steps the window really
    covers (``gamma^N`` unless the trajectory was cut short); ``done`` is 1 only for a true
    termination, never for a time-out. ``table`` holds each row's replay table index.
    """

    obs: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    next_obs: np.ndarray
    done: np.ndarray
    discount: np.ndarray
    table: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.obs.shape[0])
