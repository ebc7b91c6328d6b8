"""The car's state arrays, the frame rotation, and cars driven off any track.

The car's physics is :mod:`sophy.sim.kernel` (the model is described there, and its constants
are :func:`~sophy.sim.kernel.car_consts`). Here: :class:`CarState`, the per-car state arrays;
:func:`peak_friction` over arrays; and :class:`LooseCars`, a batch of cars on a plane with no
track, for the dynamics' tests and a car's top speed.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from sophy.sim import kernel
from sophy.sim.car import CarParams
from sophy.sim.kernel import FRAME_DT, FRAMES_PER_STEP, STEP_DT  # noqa: F401  (the simulator's clock)

# Tyre order everywhere: front-left, front-right, rear-left, rear-right.
TYRES = ("fl", "fr", "rl", "rr")


def rotate(x: np.ndarray, y: np.ndarray, c: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(x, y)`` rotated by the angle whose cosine and sine are ``c`` and ``s``: with a car's yaw,
    its body frame to the world's; pass ``-s`` for the world to the body. The one frame rotation
    of the env, the drivers and the reports."""
    return x * c - y * s, x * s + y * c


@dataclasses.dataclass
class CarState:
    """Struct of arrays for ``n`` cars (flat), written in place by the kernels."""

    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    vx: np.ndarray  # body-frame forward speed (m/s)
    vy: np.ndarray  # body-frame leftward speed (m/s)
    yaw_rate: np.ndarray  # rad/s, + counter-clockwise
    steer: np.ndarray  # road-wheel angle (rad), + left
    ax: np.ndarray  # filtered body-frame specific force (m/s^2)
    ay: np.ndarray
    tyre_load: np.ndarray  # [n, 4] N
    slip_angle: np.ndarray  # [n, 4] rad
    slip_ratio: np.ndarray  # [n, 4] estimated, dimensionless
    throttle: np.ndarray  # last applied throttle in [0, 1]
    brake: np.ndarray  # last applied brake in [0, 1]

    @classmethod
    def zeros(cls, n: int) -> "CarState":
        return cls(**{f.name: np.zeros((n, 4) if f.name in ("tyre_load", "slip_angle", "slip_ratio") else n)
                      for f in dataclasses.fields(cls)})

    def speed(self) -> np.ndarray:
        return np.hypot(self.vx, self.vy)


def peak_friction(consts, load: np.ndarray) -> np.ndarray:
    """The peak friction coefficient of tyres under ``load`` (N, any shape): the kernel's law."""
    return np.vectorize(lambda f: kernel.peak_friction(consts, f), otypes=[float])(load)


class LooseCars:
    """``n`` cars of one class on a plane with no track, walls or other cars: the car's physics
    alone. :meth:`frames` drives them."""

    def __init__(self, car: CarParams, n: int, vx: np.ndarray | float = 0.0):
        self.consts = kernel.car_consts(car)
        self.state = st = CarState.zeros(n)
        st.vx[:] = vx
        st.tyre_load[:] = self.consts.nominal_load
        self.surface_grip = np.ones((n, 4))
        track_fields = {name: np.zeros(n) for name in kernel.CarArrays._fields}
        track_fields.update(surface_grip=self.surface_grip, rel_cos=np.ones(n), active=np.ones(n, bool))
        state = {f.name: getattr(st, f.name) for f in dataclasses.fields(st)}
        self._arrays = kernel.CarArrays(**{**track_fields, **state})
        self._scratch = np.zeros((3, 4))

    def frames(self, steer, pedal, n: int = 1, drag_scale=1.0, slope=0.0) -> None:
        """``n`` frames holding ``steer`` and ``pedal`` (per car or scalars, in [-1, 1])."""
        k = len(self.state.x)
        per_car = lambda v: np.ascontiguousarray(np.broadcast_to(np.asarray(v, np.float64), (k,)))  # noqa: E731
        kernel.integrate_loose(self._arrays, self.consts, per_car(steer), per_car(pedal), per_car(drag_scale),
                               per_car(slope), int(n), self._scratch)
