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
    ``teacher_action`` ``[B, act_dim]`` is the built-in AI's action in each row's state ``obs``
    (a DAgger label, Ross et al. 2011), NaN in rows without one; ``None`` when no row has one.
    """

    obs: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    next_obs: np.ndarray
    done: np.ndarray
    discount: np.ndarray
    table: np.ndarray | None = None
    teacher_action: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.obs.shape[0])

    def rows(self, index) -> "TransitionBatch":
        """The rows ``index`` (a mask or indices) of every field present."""
        return TransitionBatch(*(None if a is None else a[index] for a in self))

    @staticmethod
    def concat(batches: "list[TransitionBatch]", table: np.ndarray | None = None) -> "TransitionBatch":
        """One batch of ``batches``' rows in order. A part without teacher labels adds NaN rows
        where another part has them; ``table`` replaces the parts' table tags."""
        if len(batches) == 1:  # one part: its arrays as they are (a sampled part is already a copy)
            one = batches[0]
            return one if table is None else TransitionBatch(*one[:6], table=table, teacher_action=one.teacher_action)
        core = [np.concatenate([getattr(b, f) for b in batches]) for f in TransitionBatch._fields[:6]]
        labelled = [b.teacher_action for b in batches if b.teacher_action is not None]
        teacher = None
        if labelled:
            width = labelled[0].shape[1]
            teacher = np.concatenate([b.teacher_action if b.teacher_action is not None
                                      else np.full((len(b), width), np.nan, np.float32) for b in batches])
        return TransitionBatch(*core, table=table, teacher_action=teacher)
