"""The frame rotation, the friction law over arrays, and cars driven off any track.

The car's physics is :mod:`sophy.sim.kernel` (the model is described there, its constants are
:func:`~sophy.sim.kernel.car_consts` and its per-car arrays :data:`~sophy.sim.kernel.CarArrays`).
:class:`LooseCars` is a batch of cars on a plane with no track, for the dynamics' tests.
"""

from __future__ import annotations

import numpy as np

from sophy.sim import kernel
from sophy.sim.car import CarParams

def rotate(x: np.ndarray, y: np.ndarray, c: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(x, y)`` rotated by the angle whose cosine and sine are ``c`` and ``s``: with a car's yaw,
    its body frame to the world's; pass ``-s`` for the world to the body. The one frame rotation
    of the env, the drivers and the reports."""
    return x * c - y * s, x * s + y * c


def peak_friction(consts, load: np.ndarray) -> np.ndarray:
    """The peak friction coefficient of tyres under ``load`` (N, any shape): the kernel's law."""
    return np.vectorize(lambda f: kernel.peak_friction(consts, f), otypes=[float])(load)


class LooseCars:
    """``n`` cars of one class on a plane with no track, walls or other cars, on full grip: the
    car's physics alone. :meth:`frames` drives them; ``state`` holds them."""

    def __init__(self, car: CarParams, n: int, vx: np.ndarray | float = 0.0):
        self.consts = kernel.car_consts(car)
        self.state = st = kernel.car_arrays(n)
        st.vx[:] = vx
        st.tyre_load[:] = self.consts.nominal_load
        st.active[:] = True
        self._scratch = np.zeros((3, 4))

    def frames(self, steer, pedal, n: int = 1, drag_scale=1.0, slope=0.0) -> None:
        """``n`` frames holding ``steer`` and ``pedal`` (per car or scalars, in [-1, 1])."""
        k = len(self.state.x)
        per_car = lambda v: np.ascontiguousarray(np.broadcast_to(np.asarray(v, np.float64), (k,)))  # noqa: E731
        kernel.integrate_loose(self.state, self.consts, per_car(steer), per_car(pedal), per_car(drag_scale),
                               per_car(slope), int(n), self._scratch)
