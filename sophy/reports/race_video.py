"""Race replays: the saved trace (npz). Videos of it are ``race_render.py``'s."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def save_replay(path: Path, trace: dict[str, np.ndarray], labels: list[str], track: str) -> Path:
    np.savez_compressed(path, **trace, labels=np.array(labels), track=np.array(track))
    return path
