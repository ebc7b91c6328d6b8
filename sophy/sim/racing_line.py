"""The minimum-curvature racing line: the line inside the width limits with least ``∫ κ² ds``.

The line is a lateral offset ``n_i`` along the centre-line normal at stations every
``LINE_SPACING_M``. Its curvature at station ``i`` is the Menger curvature of the three offset
points ``P_{i-1}, P_i, P_{i+1}`` (the inverse radius of the circle through them), so the objective
is curvature proper, not a second difference that mixes point spacing into it:

    J(n) = Σ_i κ_i(n)² ℓ_i(n),   ℓ_i = (|P_i - P_{i-1}| + |P_{i+1} - P_i|) / 2

minimised subject to ``lo_i ≤ n_i ≤ hi_i``. Gauss-Newton: the residuals ``κ_i √ℓ_i`` are
re-linearised at each iterate (their Jacobian is tridiagonal and is taken by coloured central
differences), each linearised step is the exact solution of a box-constrained least-squares
problem (projected Newton on the free set, sparse factorisation), and the true objective decides
the step length. The solve stops when the exact solution of the linearised problem would lower the
objective by less than ``REL_TOL`` of itself (near a Gauss-Newton fixed point, a KKT point of the
true problem); ``solve_line`` raises if that is not reached, so convergence is checked, never
assumed.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

LINE_SPACING_M = 4.0
REL_TOL = 1e-5  # converged: the exact linearised step would lower ∫ κ² ds by less than this share
FD_EPS_M = 1e-5  # central-difference step for the curvature Jacobian
AT_LIMIT_M = 0.05  # a station this close to its bound counts as touching the limit


class LineSolveError(RuntimeError):
    """The racing-line solve did not converge."""


@dataclasses.dataclass(frozen=True)
class LineSolve:
    offset: np.ndarray  # optimal offsets at the stations (m, + left)
    station_s: np.ndarray  # the stations' arc length along the centre line (m)
    lo: np.ndarray
    hi: np.ndarray
    objective: float  # ∫ κ² ds of the solved line (1/m)
    start_objective: float  # the same for the centre line
    iterations: int  # Gauss-Newton iterations
    predicted_gain: float  # what the last exact linearised step would still gain (share, < REL_TOL)

    @property
    def at_limit_share(self) -> float:
        """Share of stations where the line touches a width limit."""
        at = (self.offset <= self.lo + AT_LIMIT_M) | (self.offset >= self.hi - AT_LIMIT_M)
        return float(at.mean())


def _curvature_residuals(cx: np.ndarray, cy: np.ndarray, nx: np.ndarray, ny: np.ndarray,
                         n: np.ndarray) -> np.ndarray:
    """``κ_i √ℓ_i`` of the closed offset line (Menger curvature, signed + left)."""
    px, py = cx + n * nx, cy + n * ny
    ax, ay = px - np.roll(px, 1), py - np.roll(py, 1)
    bx, by = np.roll(px, -1) - px, np.roll(py, -1) - py
    la, lb = np.hypot(ax, ay), np.hypot(bx, by)
    lc = np.hypot(ax + bx, ay + by)
    kappa = 2.0 * (ax * by - ay * bx) / np.maximum(la * lb * lc, 1e-12)
    return kappa * np.sqrt(0.5 * (la + lb))


def _colours(m: int) -> np.ndarray:
    """A cyclic colouring in which stations within two of each other differ (≤ 5 colours)."""
    colour = np.arange(m) % 3
    if m % 3:  # the wrap: the last one or two stations would meet stations 0 and 1
        colour[m - m % 3:] = 3 + np.arange(m % 3)
    return colour


def _jacobian(res, n: np.ndarray, colour: np.ndarray) -> sp.csc_matrix:
    """The tridiagonal (cyclic) Jacobian of the residuals by coloured central differences."""
    m = len(n)
    rows, cols, vals = [], [], []
    near = np.stack([np.arange(m) - 1, np.arange(m), np.arange(m) + 1]) % m  # residuals touching j
    for c in range(int(colour.max()) + 1):
        pert = (colour == c) * FD_EPS_M
        diff = (res(n + pert) - res(n - pert)) / (2 * FD_EPS_M)
        for j in np.flatnonzero(colour == c):
            i = near[:, j]
            rows.append(i)
            cols.append(np.full(3, j))
            vals.append(diff[i])
    return sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(m, m))


def box_least_squares(A: sp.spmatrix, b: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                      damping: float = 0.0, max_iter: int = 200) -> np.ndarray:
    """Exact minimiser of ``|A x + b|² + damping |x|²`` subject to ``lo < hi`` bounds on ``x``.

    A primal-dual interior-point method (the Newton systems are banded: ``AᵀA`` plus diagonals)
    runs until the KKT residuals are ~1e-12 of their scale; the active set it identifies is then
    polished by solving the equality-constrained problem on the free variables exactly, kept when
    it satisfies every KKT condition. Raises :class:`LineSolveError` otherwise.
    """
    H = (A.T @ A + damping * sp.identity(A.shape[1])).tocsc()
    g = A.T @ b
    scale = max(float(np.abs(g).max()), float(np.abs(H.diagonal()).max()), 1e-30)
    x = 0.5 * (lo + hi)
    s1, s2 = x - lo, hi - x
    z1 = np.full_like(x, scale * 1e-2)
    z2 = z1.copy()
    for _ in range(max_iter):
        rd = H @ x + g - z1 + z2
        mu = float((s1 @ z1 + s2 @ z2) / (2 * len(x)))
        if np.abs(rd).max() <= 1e-12 * scale and mu <= 1e-14 * scale:
            break
        sigma = 0.1
        rhs = -rd + sigma * mu / s1 - z1 - sigma * mu / s2 + z2
        K = (H + sp.diags(z1 / s1 + z2 / s2)).tocsc()
        dx = splu(K).solve(rhs)
        dz1 = (sigma * mu - s1 * z1 - z1 * dx) / s1
        dz2 = (sigma * mu - s2 * z2 + z2 * dx) / s2
        alpha = 1.0
        for v, dv in ((s1, dx), (s2, -dx), (z1, dz1), (z2, dz2)):
            neg = dv < 0
            if neg.any():
                alpha = min(alpha, 0.995 * float(np.min(-v[neg] / dv[neg])))
        x = x + alpha * dx
        s1, s2 = x - lo, hi - x
        z1, z2 = z1 + alpha * dz1, z2 + alpha * dz2
    else:
        raise LineSolveError("box-constrained least squares: the interior-point method did not converge")
    return _polish(H, g, lo, hi, x, z1 > s1, z2 > s2, scale)


def _polish(H: sp.csc_matrix, g: np.ndarray, lo: np.ndarray, hi: np.ndarray, x: np.ndarray,
            at_lo: np.ndarray, at_hi: np.ndarray, scale: float) -> np.ndarray:
    """The exact solution for an identified active set, if it passes the KKT test; else ``x``."""
    fixed = at_lo | at_hi
    xp = np.where(at_lo, lo, np.where(at_hi, hi, 0.0))
    free = np.flatnonzero(~fixed)
    if len(free):
        rhs = -(g + H @ xp)[free]
        xp[free] = splu(H[free][:, free].tocsc()).solve(rhs)
    grad = H @ xp + g
    tol = 1e-9 * scale
    ok = (
        np.all(xp[free] >= lo[free] - 1e-12) and np.all(xp[free] <= hi[free] + 1e-12)
        and np.all(grad[at_lo] >= -tol) and np.all(grad[at_hi] <= tol)
    )
    return np.clip(xp, lo, hi) if ok else x


def solve_line(x: np.ndarray, y: np.ndarray, normal: np.ndarray, lo: np.ndarray, hi: np.ndarray,
               s: np.ndarray, max_iter: int = 60) -> LineSolve:
    """Minimise ``∫ κ² ds`` over offsets within ``[lo, hi]`` at the given closed-loop stations."""
    if np.any(lo > hi):
        raise ValueError("the width limits cross: lo > hi somewhere")
    nx, ny = normal[:, 0], normal[:, 1]

    def res(n: np.ndarray) -> np.ndarray:
        return _curvature_residuals(x, y, nx, ny, n)

    def objective(n: np.ndarray) -> float:
        return float(np.sum(res(n) ** 2))

    colour = _colours(len(x))
    n = np.clip(np.zeros(len(x)), lo, hi)
    start = cost = objective(n)
    for it in range(1, max_iter + 1):
        r = res(n)
        A = _jacobian(res, n, colour)
        # A tiny damping keeps straights (where shifting sideways costs nothing) well posed.
        d = box_least_squares(A, r, lo - n, hi - n, damping=1e-12 * max(cost, 1e-12))
        step = float(np.abs(d).max())
        predicted = cost - float(np.sum((r + A @ d) ** 2))
        if predicted <= REL_TOL * cost:
            return LineSolve(n, s, lo, hi, cost, start, it, predicted / cost)
        alpha = 1.0
        while alpha > 1e-6:
            trial = n + alpha * d
            c_trial = objective(trial)
            if c_trial < cost:
                break
            alpha *= 0.5
        else:
            raise LineSolveError(f"racing line: no descent at iteration {it} (step {step:.3g} m)")
        n, cost = trial, c_trial
    raise LineSolveError(f"racing line did not converge in {max_iter} iterations (last step {step:.3g} m)")
