"""The quantile Huber loss as one compiled pass (numba, cached on disk).

The torch expression of the loss (:class:`sophy.agent.losses._QuantileHuber`) runs about nine
elementwise passes over a ``[K, B, N, M]`` tensor (2 x 256 x 32 x 32 floats for the CPU preset)
and keeps one of them for the backward pass. This kernel walks the same pairs once, in
registers, and writes the per-sample loss and its gradient in the predictions, which is all
the critic update needs: the targets are constants there. On 2 cores it took the loss from
about 15 % of an update to about 2 %.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, fastmath={"reassoc", "nsz", "contract"})
def quantile_huber_rows(pred, target, tau, kappa, loss, grad):  # pragma: no cover - compiled
    """``pred [R, M]`` against ``target [B, N]`` (row ``r`` uses target row ``r % B``, so the
    rows of ``K`` stacked critics share one target): ``loss[r] = sum_i mean_j rho_i(u_ij)`` and
    ``grad[r, i] = d loss[r] / d pred[r, i] = -mean_j w_ij clamp(u_ij, -kappa, kappa)``, with
    ``u_ij = target_j - pred_i`` and ``w_ij = |tau_i - 1{u_ij < 0}|``. Sums run in float64."""
    rows, m = pred.shape
    b, n = target.shape
    for r in range(rows):
        t = target[r % b]
        total = 0.0
        for i in range(m):
            z = pred[r, i]
            above = tau[i]
            flip = 1.0 - 2.0 * above  # w = tau + (1 - 2 tau) 1{u < 0}: branch-free, so j vectorises
            g = 0.0
            for j in range(n):
                u = t[j] - z
                c = min(max(u, -kappa), kappa)
                wc = (above + flip * (u < 0.0)) * c
                total += wc * (u - 0.5 * c)
                g += wc
            grad[r, i] = -g / n
        loss[r] = total / n


def quantile_huber_forward(pred: np.ndarray, target: np.ndarray, kappa: float) -> tuple[np.ndarray, np.ndarray]:
    """The per-row loss ``[R]`` and its gradient in ``pred`` ``[R, M]``, float32 (see above)."""
    m = pred.shape[1]
    tau = ((2 * np.arange(m) + 1) / (2 * m)).astype(np.float64)
    loss = np.empty(pred.shape[0], np.float32)
    grad = np.empty(pred.shape, np.float32)
    quantile_huber_rows(pred, target, tau, float(kappa), loss, grad)
    return loss, grad


def warm_up() -> float:
    """Compile (or load from numba's on-disk cache) the loss kernel; the seconds it took.
    ``make install`` runs it beside the simulator's warm-up."""
    import time

    t0 = time.perf_counter()
    quantile_huber_forward(np.zeros((2, 4), np.float32), np.zeros((2, 4), np.float32), 1.0)
    return time.perf_counter() - t0
