"""N-step transitions built from trajectories written step by step, for many streams at once.

A *stream* is one agent car. Each :meth:`NStepWriter.add` call writes one step for every active
stream: the observation, the action, the reward that followed, the next observation and whether
the trajectory terminated or was truncated there. The writer keeps the last N steps per stream
and emits

- a full window ``(s_t, a_t, R = sum_{i<N} gamma^i r_{t+i}, s_{t+N}, done, gamma^N)`` as soon as a
  stream has N steps, and
- at a trajectory end, every window still open, each cut short at the end: its reward sums the
  ``k < N`` steps it covers and its discount is ``gamma^k``. A terminated window has ``done = 1``
  (no bootstrap); a truncated one (time-out, the scenario's limit) keeps ``done = 0`` and
  bootstraps from the true final observation (docs/paper.md §9).

A window never crosses a trajectory boundary: a stream's history is cleared at each end.
"""

from __future__ import annotations

import numpy as np

from sophy.core.batch import TransitionBatch


class NStepWriter:
    def __init__(self, n_streams: int, obs_dim: int, act_dim: int, n_step: int, gamma: float):
        if n_step < 1:
            raise ValueError("n_step must be >= 1")
        self.n_streams, self.n_step, self.gamma = int(n_streams), int(n_step), float(gamma)
        s, n = self.n_streams, self.n_step
        self._obs = np.zeros((s, n, obs_dim), np.float32)
        self._act = np.zeros((s, n, act_dim), np.float32)
        self._rew = np.zeros((s, n), np.float64)
        self._teacher: np.ndarray | None = None  # the teacher's action per step, once one is given
        self._head = np.zeros(s, np.int64)  # slot of the next write, per stream (ring of N)
        self._count = np.zeros(s, np.int64)  # steps held, <= N
        self._powers = self.gamma ** np.arange(n + 1)
        self.last_streams = np.zeros(0, np.int64)

    def pending(self) -> np.ndarray:
        """Steps held per stream (windows not yet emitted)."""
        return self._count.copy()

    def clear(self, streams: np.ndarray | None = None) -> None:
        """Drop the open windows of ``streams`` (indices, as ``add`` takes them, or a boolean
        mask; default: all), e.g. at a world reset without an end step."""
        self._count[slice(None) if streams is None else np.asarray(streams)] = 0

    def add(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        next_obs: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
        active: np.ndarray | None = None,
        teacher_action: np.ndarray | None = None,
        next_proposals: np.ndarray | None = None,
        streams: np.ndarray | None = None,
    ) -> TransitionBatch:
        """Write one step for every active stream; return the transitions completed by it.

        Row ``i`` of every array is stream ``streams[i]`` (default: all streams in order, the
        arrays ``[n_streams, ...]``), so a caller that steps some streams passes their rows and
        indices, never a full scatter; rows with ``active`` False are ignored. ``teacher_action``
        (NaN rows: no label) is the label of ``obs``; a window carries its first step's.
        ``next_proposals`` ``[rows, P, act_dim]`` are the teacher's candidates at ``next_obs``;
        a window carries those of the state it bootstraps from, its last step's.
        """
        s, n = self.n_streams, self.n_step
        streams = np.arange(s) if streams is None else np.asarray(streams, np.int64)
        given = np.ones(streams.size, bool) if active is None else np.asarray(active, bool)
        sel = np.flatnonzero(given)
        rows = streams[sel]
        row_of = np.zeros(s, np.int64)  # each stream's row in the arrays given
        row_of[streams] = np.arange(streams.size)
        active = np.zeros(s, bool)
        active[rows] = True
        terminated_s = np.zeros(s, bool)
        terminated_s[rows] = np.asarray(terminated, bool)[sel]
        ended = terminated_s.copy()
        ended[rows] |= np.asarray(truncated, bool)[sel]
        slot = self._head[rows]
        self._obs[rows, slot] = obs[sel]
        self._act[rows, slot] = action[sel]
        self._rew[rows, slot] = reward[sel]
        if teacher_action is not None and self._teacher is None:
            self._teacher = np.full(self._act.shape, np.nan, np.float32)
        if self._teacher is not None:
            self._teacher[rows, slot] = np.nan if teacher_action is None else teacher_action[sel]
        self._head[rows] = (slot + 1) % n
        self._count[rows] = np.minimum(self._count[rows] + 1, n)

        full = active & ~ended & (self._count == n)
        stream, length = self._closing(full, ended)
        at = row_of[stream]  # the emitted windows' rows in the arrays given
        batch = self._windows(stream, length, np.asarray(next_obs, np.float32)[at], terminated_s[stream])
        if next_proposals is not None:
            batch = batch.with_fields(next_proposals=np.asarray(next_proposals, np.float32)[at])
        self.last_streams = stream  # the stream of each emitted row
        self._count[full] = n - 1  # the oldest step has left the window
        self._count[ended] = 0
        return batch

    def _closing(self, full: np.ndarray, ended: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The windows that close now, as (stream, length k), oldest window first: the full
        streams' one window of N, and at an end every open window of length count..1."""
        n = self.n_step
        out_stream = [np.flatnonzero(full)]
        out_len = [np.full(out_stream[0].size, n)]
        for k in range(n, 0, -1):
            rows_k = np.flatnonzero(ended & (self._count >= k))
            out_stream.append(rows_k)
            out_len.append(np.full(rows_k.size, k))
        return np.concatenate(out_stream), np.concatenate(out_len)

    def _windows(self, stream: np.ndarray, length: np.ndarray, next_obs: np.ndarray, done: np.ndarray) -> TransitionBatch:
        """The windows of ``stream`` (``length`` steps each), ``next_obs`` and ``done`` already
        one row per window."""
        n = self.n_step
        newest = (self._head[stream] - 1) % n
        start = (newest - length + 1) % n  # slot of s_t for each window
        offsets = np.arange(n)
        slots = (start[:, None] + offsets[None, :]) % n
        inside = offsets[None, :] < length[:, None]
        rewards = self._rew[stream[:, None], slots]
        ret = np.where(inside, rewards * self._powers[None, :n], 0.0).sum(axis=1)
        return TransitionBatch(
            obs=self._obs[stream, start].copy(),
            action=self._act[stream, start].copy(),
            reward=ret.astype(np.float32)[:, None],
            next_obs=next_obs,
            done=done.astype(np.float32)[:, None],
            discount=self._powers[length].astype(np.float32)[:, None],
            teacher_action=None if self._teacher is None else self._teacher[stream, start].copy(),
        )
