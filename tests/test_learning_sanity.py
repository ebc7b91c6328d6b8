"""Learning sanity (slow): the CPU QR-SAC preset solves Pendulum-v1 within 20,000 env steps."""

import pytest

from sophy.agent.config import QRSACConfig
from sophy.learner.gym_loop import train_gym


@pytest.mark.slow
def test_cpu_preset_solves_pendulum():
    algo = QRSACConfig.preset("qr_sac")
    result = train_gym("Pendulum-v1", total_steps=20_000, algo=algo, target_return=-250.0, seed=0)
    assert result.solved, result.evals
    assert result.best_return >= -250.0
