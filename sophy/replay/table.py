"""One replay table: a fixed-capacity ring of N-step transitions, allocated once.

Observations may be stored as float16 (``obs_dtype="float16"``), which halves the dominant part of
the memory: the features are standardised to roughly [-1.7, 1.7], where float16 keeps about three
significant digits. Everything else is float32. A sampled batch carries the observations in the
table's own dtype, and the learner widens them in torch (``QRSACLearner._tensors``): numpy's
float16 to float32 cast took 0.35 ms a ``[256, 626]`` array on an AVX2 host, torch's 0.02 ms, and
a batch holds two.
"""

from __future__ import annotations

import numpy as np

from sophy.core.batch import TransitionBatch

#: Fill value for storage never written: reads of uninitialised rows show up as NaN.
UNWRITTEN = np.nan


class ReplayTable:
    def __init__(self, name: str, capacity: int, obs_dim: int, act_dim: int, obs_dtype: str = "float32"):
        if capacity < 1:
            raise ValueError(f"replay table {name!r}: capacity must be >= 1")
        dtype = np.dtype(obs_dtype)
        if dtype not in (np.float16, np.float32):
            raise ValueError(f"replay table {name!r}: obs_dtype must be float16 or float32, got {obs_dtype}")
        self.name, self.capacity = name, int(capacity)
        self.obs = np.full((capacity, obs_dim), UNWRITTEN, dtype)
        self.next_obs = np.full((capacity, obs_dim), UNWRITTEN, dtype)
        self.action = np.full((capacity, act_dim), UNWRITTEN, np.float32)
        self.reward = np.full((capacity, 1), UNWRITTEN, np.float32)
        self.done = np.full((capacity, 1), UNWRITTEN, np.float32)
        self.discount = np.full((capacity, 1), UNWRITTEN, np.float32)
        # the teacher's action in each row's state (NaN: no label), allocated at the first label
        self.teacher_action: np.ndarray | None = None
        # the teacher's candidates at each row's next state ([P, A] a row), at the first given
        self.next_proposals: np.ndarray | None = None
        self.inserted = 0  # transitions ever written
        self.sampled = 0  # transitions ever drawn

    def __len__(self) -> int:
        return min(self.inserted, self.capacity)

    @property
    def nbytes(self) -> int:
        arrays = (self.obs, self.next_obs, self.action, self.reward, self.done, self.discount, self.teacher_action,
                  self.next_proposals)
        return sum(a.nbytes for a in arrays if a is not None)

    def add(self, batch: TransitionBatch) -> None:
        n = len(batch)
        if n == 0:
            return
        if n > self.capacity:  # only the newest rows survive a write larger than the ring
            batch = TransitionBatch(*(None if a is None else a[-self.capacity :] for a in batch))
            self.inserted += n - self.capacity
            n = self.capacity
        idx = (self.inserted + np.arange(n)) % self.capacity
        self.obs[idx] = batch.obs
        self.next_obs[idx] = batch.next_obs
        self.action[idx] = batch.action
        self.reward[idx] = batch.reward
        self.done[idx] = batch.done
        self.discount[idx] = batch.discount
        if batch.teacher_action is not None and self.teacher_action is None:
            self.teacher_action = np.full(self.action.shape, np.nan, np.float32)
        if self.teacher_action is not None:
            self.teacher_action[idx] = np.nan if batch.teacher_action is None else batch.teacher_action
        if batch.next_proposals is not None and self.next_proposals is None:
            self.next_proposals = np.full((self.capacity, *batch.next_proposals.shape[1:]), np.nan, np.float32)
        if self.next_proposals is not None:
            self.next_proposals[idx] = np.nan if batch.next_proposals is None else batch.next_proposals
        self.inserted += n

    def gather(self, idx: np.ndarray) -> TransitionBatch:
        return TransitionBatch(
            obs=self.obs[idx],  # in the table's dtype (float16 or float32): the learner widens it
            action=self.action[idx],
            reward=self.reward[idx],
            next_obs=self.next_obs[idx],
            done=self.done[idx],
            discount=self.discount[idx],
            teacher_action=None if self.teacher_action is None else self.teacher_action[idx],
            next_proposals=None if self.next_proposals is None else self.next_proposals[idx],
        )

    def sample(self, count: int, rng: np.random.Generator) -> TransitionBatch:
        """``count`` rows drawn uniformly with replacement."""
        if len(self) == 0:
            raise ValueError(f"replay table {self.name!r} is empty")
        self.sampled += count
        return self.gather(rng.integers(0, len(self), size=count))
