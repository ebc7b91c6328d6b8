"""The transition batch that flows from replay to the learner (layer 0, shared by both)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class TransitionBatch(NamedTuple):
    """A batch of N-step transitions, as numpy arrays.

    ``obs`` and ``next_obs`` come from the replay in its storage dtype (``replay.obs_dtype``:
    float16 or float32); the learner widens them. Everything else is float32.

    ``reward``, ``done`` and ``discount`` are ``[B, 1]`` (never ``[B]``: a flat tensor broadcasts
    to ``[B, B]`` against ``[B, 1]`` log-probs). ``reward`` is the discounted N-step sum
    ``sum_i gamma^i r_{t+i}``; ``discount`` is ``gamma^k`` for the ``k`` steps the window really
    covers (``gamma^N`` unless the trajectory was cut short); ``done`` is 1 only for a true
    termination, never for a time-out. ``table`` holds each row's replay table index.
    ``teacher_action`` ``[B, act_dim]`` is the built-in AI's action in each row's state ``obs``
    (a DAgger label, Ross et al. 2011), NaN in rows without one; ``None`` when no row has one.
    ``next_proposals`` ``[B, P, act_dim]`` are the teacher's candidate actions at each row's
    next state ``next_obs`` (the proposal's target, ``sophy.agent.proposal``), NaN where none.
    """

    obs: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    next_obs: np.ndarray
    done: np.ndarray
    discount: np.ndarray
    table: np.ndarray | None = None
    teacher_action: np.ndarray | None = None
    next_proposals: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.obs.shape[0])

    def with_fields(self, **fields) -> "TransitionBatch":
        """A copy with ``fields`` replaced (``_replace`` would check the tuple's length with
        :meth:`__len__`, the rows)."""
        return TransitionBatch(**{**{f: getattr(self, f) for f in TransitionBatch._fields}, **fields})

    def rows(self, index) -> "TransitionBatch":
        """The rows ``index`` (a mask or indices) of every field present."""
        return TransitionBatch(*(None if a is None else a[index] for a in self))

    @staticmethod
    def concat(batches: "list[TransitionBatch]", table: np.ndarray | None = None) -> "TransitionBatch":
        """One batch of ``batches``' rows in order. A part without teacher labels or proposals
        adds NaN rows where another part has them; ``table`` replaces the parts' table tags."""
        if len(batches) == 1:  # one part: its arrays as they are (a sampled part is already a copy)
            one = batches[0]
            return one if table is None else one.with_fields(table=table)
        core = [np.concatenate([getattr(b, f) for b in batches]) for f in TransitionBatch._fields[:6]]
        return TransitionBatch(*core, table=table, teacher_action=_concat_optional(batches, "teacher_action"),
                               next_proposals=_concat_optional(batches, "next_proposals"))


def _concat_optional(batches: "list[TransitionBatch]", name: str) -> np.ndarray | None:
    """An optional field of ``batches`` in one array, NaN rows for the parts without it."""
    present = [getattr(b, name) for b in batches if getattr(b, name) is not None]
    if not present:
        return None
    shape = present[0].shape[1:]
    return np.concatenate([getattr(b, name) if getattr(b, name) is not None
                           else np.full((len(b), *shape), np.nan, np.float32) for b in batches])
