"""Learning sanity: the CPU QR-SAC preset on gymnasium Pendulum-v1.

Goal (issue): mean exploit return >= -250 over 10 episodes within 20,000 env steps.
Prints one JSON line last.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sophy.agent.config import QRSACConfig  # noqa: E402
from sophy.learner.gym_loop import train_gym  # noqa: E402


def main() -> None:
    threads = int(sys.argv[1]) if len(sys.argv) > 1 else 2
    seed = int(sys.argv[2]) if len(sys.argv) > 2 else 0
    torch.set_num_threads(threads)
    algo = QRSACConfig.preset("qr_sac", seed)
    result = train_gym("Pendulum-v1", total_steps=20_000, algo=algo, target_return=-250.0, seed=seed,
                       log=lambda m, s: print(s, {k: round(v, 3) for k, v in m.items()}, flush=True))
    print(json.dumps({
        "env": result.env_id, "preset": "qr_sac", "threads": threads, "seed": seed,
        "solved": result.solved, "steps_to_solve": result.steps if result.solved else None,
        "updates": result.updates, "wall_s": round(result.wall_s, 1),
        "best_mean_return": round(result.best_return, 1),
        "evals": [{k: round(v, 1) for k, v in e.items()} for e in result.evals],
        "goal_return": -250.0, "goal_steps": 20_000,
    }))


if __name__ == "__main__":
    main()
