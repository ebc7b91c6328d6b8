"""A plain single-env QR-SAC loop on a gymnasium task: the learner's sanity check.

It wires the same pieces as ``sophy train`` (N-step writer, one replay table, stratified sampler,
:class:`QRSACLearner`; ``updates_per_step`` its ratio of updates to data) around a gymnasium env, so a broken loss or replay shows up
on a task with a known answer (``Pendulum-v1``) before hours of racing are spent.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

from sophy.agent.config import QRSACConfig
from sophy.agent.qr_sac import QRSACLearner
from sophy.replay import MultiTableReplay, NStepWriter, ReplayConfig


@dataclass
class GymLoopResult:
    env_id: str
    solved: bool
    steps: int
    updates: int
    wall_s: float
    evals: list[dict] = field(default_factory=list)

    @property
    def best_return(self) -> float:
        return max((e["mean_return"] for e in self.evals), default=float("-inf"))


def evaluate(env: gym.Env, learner: QRSACLearner, episodes: int, seed: int) -> float:
    """Mean undiscounted return of the exploit policy over ``episodes`` episodes."""
    low, high = env.action_space.low, env.action_space.high
    returns = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        total, done = 0.0, False
        while not done:
            a = learner.act(obs[None], explore=False)[0]
            obs, r, term, trunc, _ = env.step(low + (a + 1.0) * 0.5 * (high - low))
            total += float(r)
            done = term or trunc
        returns.append(total)
    return float(np.mean(returns))


def train_gym(
    env_id: str = "Pendulum-v1",
    total_steps: int = 20_000,
    algo: QRSACConfig | None = None,
    replay: ReplayConfig | None = None,
    random_steps: int = 1_000,
    updates_per_step: float = 1.0,
    eval_every: int = 2_000,
    eval_episodes: int = 10,
    target_return: float | None = None,
    seed: int = 0,
    log: Callable[[dict, int], None] | None = None,
) -> GymLoopResult:
    """Train until ``total_steps`` env steps, or until an eval reaches ``target_return``."""
    algo = algo or QRSACConfig(seed=seed)
    replay_cfg = replay or ReplayConfig(capacity_per_table=total_steps, min_fill=random_steps, seed=seed)
    env, eval_env = gym.make(env_id), gym.make(env_id)
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    low, high = env.action_space.low, env.action_space.high
    learner = QRSACLearner(obs_dim, act_dim, algo)
    buffer = MultiTableReplay(replay_cfg, {"main": 1.0}, obs_dim, act_dim, algo.batch_size)
    writer = NStepWriter(1, obs_dim, act_dim, algo.n_step, algo.gamma)
    rng = np.random.default_rng(seed)
    result = GymLoopResult(env_id, False, 0, 0, 0.0)
    t0 = time.perf_counter()
    obs, _ = env.reset(seed=seed)
    owed = 0.0
    for step in range(1, total_steps + 1):
        if step <= random_steps:
            action = rng.uniform(-1.0, 1.0, size=act_dim).astype(np.float32)
        else:
            action = learner.act(obs[None], explore=True)[0]
        next_obs, reward, term, trunc, _ = env.step(low + (action + 1.0) * 0.5 * (high - low))
        done = np.array([term]), np.array([trunc])
        buffer.add("main", writer.add(obs[None], action[None], np.array([reward]), next_obs[None], *done))
        obs = next_obs
        if term or trunc:
            obs, _ = env.reset()
        if buffer.ready():
            owed += updates_per_step
            while owed >= 1.0:
                metrics = learner.update(buffer.sample())
                owed -= 1.0
            if log and learner.updates % 500 == 0:
                log(metrics, step)
        if step % eval_every == 0:
            mean_return = evaluate(eval_env, learner, eval_episodes, seed=10_000 + step)
            result.evals.append({"step": step, "mean_return": mean_return, "wall_s": time.perf_counter() - t0})
            if log:
                log({"eval_mean_return": mean_return}, step)
            if target_return is not None and mean_return >= target_return:
                result.solved = True
                result.steps = step
                break
        result.steps = step
    result.updates = learner.updates
    result.wall_s = time.perf_counter() - t0
    return result
