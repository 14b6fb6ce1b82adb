"""PointForceFit: one force at each of many points of a body, fitted to a joint torque by weighted least squares.

For a point ``p`` (in the frame of the body's joint) the torque of a force ``f`` is
``tau = J_P^T f`` with ``J_P = J_v - [p]x J_w`` (the joint's ``LOCAL`` Jacobian ``(J_v; J_w)``), so
``A(p) = J_v^T + J_w^T [p]x`` and the weighted normal equations are 3 x 3:

    G(p) = A^T W A,   b(p) = A^T W tau,   f = G^{-1} b,   chi2 = tau^T W tau - 2 b^T f + f^T G f.

With ``H = W^{1/2} [J_v^T, J_w^T E_x, J_w^T E_y, J_w^T E_z] = W^{1/2} J^T B`` (``E_a = [e_a]x``,
``B = blockdiag(I_3, [E_x, E_y, E_z])``) and ``m = (1, p)``: ``G(p) = sum_AB m_A m_B H_A^T H_B``, a
quadratic in ``p`` whose coefficients are a constant linear map of ``J W J^T``, and
``b(p) = sum_A m_A H_A^T W^{1/2} tau``. The monomials of each point are formed once; a call forms
the coefficients (a 60 x 36 product) and runs the per-point arithmetic on contiguous rows. The force
is kept in the friction cone around the inward normal (projected onto it where it leaves it).

The per-point arithmetic runs as one compiled loop where numba is installed (the ``fast`` extra:
``pip install "multipoint_ctrl[fast]"``), else as some 20 numpy calls over the points, whose
overhead (about 1 us each) is most of a per-tick fit's cost. Both give the same numbers to
rounding; ``MULTIPOINT_CTRL_JIT=0`` in the environment keeps numpy (:func:`jit`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable

import numpy as np
import pinocchio as pin

__all__ = ["PointForceFit", "monomials", "jit"]


def _fit_loop(
    monoT: np.ndarray,
    mT: np.ndarray,
    nT: np.ndarray,
    coef: np.ndarray,
    h: np.ndarray,
    tau_w: float,
    mu: float,
    chi: np.ndarray,
    out: np.ndarray,
) -> None:  # pragma: no cover  (compiled by numba; its Python twin is PointForceFit._fit_numpy)
    """:meth:`PointForceFit.fit`'s arithmetic, one point at a time, into ``chi`` (N,) and ``out`` (3, N)."""
    inv = 1.0 / (1.0 + mu * mu)
    for i in range(monoT.shape[1]):
        g0 = g1 = g2 = g3 = g4 = g5 = 0.0
        for k in range(10):
            m = monoT[k, i]
            g0 += coef[k, 0] * m
            g1 += coef[k, 1] * m
            g2 += coef[k, 2] * m
            g3 += coef[k, 3] * m
            g4 += coef[k, 4] * m
            g5 += coef[k, 5] * m
        b0 = b1 = b2 = 0.0
        for a in range(4):
            m = mT[a, i]
            b0 += h[a, 0] * m
            b1 += h[a, 1] * m
            b2 += h[a, 2] * m
        c00, c01, c02 = g3 * g5 - g4 * g4, g2 * g4 - g1 * g5, g1 * g4 - g2 * g3
        c11, c12, c22 = g0 * g5 - g2 * g2, g1 * g2 - g0 * g4, g0 * g3 - g1 * g1
        det = g0 * c00 + g1 * c01 + g2 * c02
        f0 = (c00 * b0 + c01 * b1 + c02 * b2) / det
        f1 = (c01 * b0 + c11 * b1 + c12 * b2) / det
        f2 = (c02 * b0 + c12 * b1 + c22 * b2) / det
        x = tau_w - (b0 * f0 + b1 * f1 + b2 * f2)
        n0, n1, n2 = nT[0, i], nT[1, i], nT[2, i]
        sn = f0 * n0 + f1 * n1 + f2 * n2
        t0, t1, t2 = f0 - sn * n0, f1 - sn * n1, f2 - sn * n2
        tn = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
        if tn + mu * sn > 0.0:  # outside the cone: its projection, and what it costs
            cc = max(mu * tn - sn, 0.0) * inv
            r = mu / max(tn, 1e-300)
            p0, p1, p2 = cc * (r * t0 - n0), cc * (r * t1 - n1), cc * (r * t2 - n2)
            d0, d1, d2 = p0 - f0, p1 - f1, p2 - f2
            x += (
                g0 * d0 * d0
                + 2.0 * g1 * d0 * d1
                + 2.0 * g2 * d0 * d2
                + g3 * d1 * d1
                + 2.0 * g4 * d1 * d2
                + g5 * d2 * d2
            )
            f0, f1, f2 = p0, p1, p2
        chi[i] = x
        out[0, i], out[1, i], out[2, i] = f0, f1, f2


def _compiled() -> Callable[..., None] | None:
    """The compiled :func:`_fit_loop`, or None without numba (or with ``MULTIPOINT_CTRL_JIT=0``)."""
    if os.environ.get("MULTIPOINT_CTRL_JIT", "1") == "0":
        return None
    try:
        import numba
    except ImportError:
        return None
    kernel: Callable[..., None] = numba.njit(cache=True, nogil=True)(_fit_loop)
    return kernel


#: numba's kernel once a fit was made (numba is imported then, not with the package: it loads yaml)
_KERNEL: Callable[..., None] | None = None
_RESOLVED = False


def jit() -> bool:
    """Whether :meth:`PointForceFit.fit` runs compiled: numba found and ``MULTIPOINT_CTRL_JIT`` not 0."""
    global _KERNEL, _RESOLVED
    if not _RESOLVED:
        _KERNEL, _RESOLVED = _compiled(), True
    return _KERNEL is not None


#: ``G(p)``'s monomials ``m_A m_B`` (``A <= B``) over ``m = (1, p_x, p_y, p_z)``, and its distinct entries.
_PAIRS = ((0, 0), (0, 1), (0, 2), (0, 3), (1, 1), (1, 2), (1, 3), (2, 2), (2, 3), (3, 3))
_ENTRIES = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
#: ``G``'s 3 x 3 entries as indices into its distinct ones (the order of ``_ENTRIES``).
_FULL = np.array([[0, 1, 2], [1, 3, 4], [2, 4, 5]])
#: ``G``'s cofactors (the order of ``_ENTRIES``), each ``g[a] g[b] - g[c] g[d]``: rows a, b, c, d.
_COF = np.array([(3, 5, 4, 4), (2, 4, 1, 5), (1, 4, 2, 3), (0, 5, 2, 2), (1, 2, 0, 4), (0, 3, 1, 1)]).T
#: The rows ``i`` and ``j`` of ``G``'s distinct entries (the order of ``_ENTRIES``).
_ROWS = np.array(_ENTRIES).T


#: ``_PAIRS`` as two index rows
_PA, _PB = np.array(_PAIRS).T


def monomials(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``G``'s monomials (10, N) and ``(1, p)`` (4, N) of points ``p`` (N x 3), as :meth:`PointForceFit.fit` takes."""
    m = np.empty((4, len(points)))
    m[0] = 1.0
    m[1:] = np.asarray(points).T
    return m[_PA] * m[_PB], m


class PointForceFit:
    """The fit's constant parts for a set of points and normals (module docstring).

    Args:
        points_J: the points, each in its joint's frame [m] (N x 3).
        normals_J: their outward unit normals, same frames (N x 3).
        weights: ``W``'s diagonal, ``1 / sigma^2`` per joint [1/(N m)^2].
        friction: ``mu`` of the cone ``|f_t| <= mu f_n``.

    Attributes:
        monoT: each point's monomials of ``G`` (10, N); ``mT``: ``(1, p)`` (4, N); ``nT``: the normals
            (3, N), all contiguous rows (the arithmetic runs on (N,) rows, not strided columns).
    """

    def __init__(self, points_J: np.ndarray, normals_J: np.ndarray, weights: np.ndarray, friction: float) -> None:
        self.monoT, self.mT = monomials(points_J)
        self.nT = np.ascontiguousarray(np.asarray(normals_J).T)
        self.friction = float(friction)
        self._w = np.asarray(weights, dtype=float)
        B = np.zeros((6, 12))  # J^T B = [J_v^T, J_w^T E_x, J_w^T E_y, J_w^T E_z], [p]x = sum_a p_a E_a
        B[:3, :3] = np.eye(3)
        B[3:, 3:] = np.hstack([pin.skew(e) for e in np.eye(3)])
        self._B = B
        # coefficient (A, B) entry (i, j) of G = H^T H is gram[3A + i, 3B + j] (+ gram[3B + i, 3A + j], A < B)
        ai = np.array([[3 * a + i for i, _ in _ENTRIES] for a, _ in _PAIRS])
        bj = np.array([[3 * b + j for _, j in _ENTRIES] for _, b in _PAIRS])
        bi = np.array([[3 * b + i for i, _ in _ENTRIES] for _, b in _PAIRS])
        aj = np.array([[3 * a + j for _, j in _ENTRIES] for a, _ in _PAIRS])
        twice = np.array([[float(a != b)] for a, b in _PAIRS])
        self._coef_map = np.empty((60, 36))  # coef.ravel() = map @ (J W J^T).ravel()
        for k in range(36):
            gram = B.T @ np.eye(36)[k].reshape(6, 6) @ B
            self._coef_map[:, k] = (gram[ai, bj] + twice * gram[bi, aj]).ravel()
        #: ``d^T G d`` over the distinct entries: the off-diagonal ones count twice
        self._twice = np.array([[1.0], [2.0], [2.0], [1.0], [2.0], [1.0]])
        self._ridge = np.zeros(60)  # G ~ sum(w) (0.1 m)^2 on a link: a ridge 1e-12 sum(w) m^2 moves no fit
        self._ridge[[0, 3, 5]] = 1e-12 * float(np.sum(self._w))  # constant monomial, diagonal entries
        if jit() and self.monoT.shape[1]:  # compiled now (or read from numba's cache), not in a tick
            coef, h = self.coefficients(np.eye(6, len(self._w)), np.ones(len(self._w)))
            for cols in (slice(0, 1), [0]):  # a strided view (a joint's range) and a copy (a neighbourhood)
                self.fit(self.monoT[:, cols], self.mT[:, cols], self.nT[:, cols], coef, h, 1.0)

    def coefficients(self, J: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``G``'s (10, 6) and ``b``'s (4, 3) coefficients for a joint's ``LOCAL`` Jacobian ``J`` and ``tau``."""
        Jw = J * self._w  # H^T H = B^T (J W J^T) B, linear in J W J^T
        coef = (self._coef_map @ (Jw @ J.T).ravel() + self._ridge).reshape(10, 6)
        return coef, (self._B.T @ (Jw @ tau)).reshape(4, 3)

    def fit(
        self, monoT: np.ndarray, mT: np.ndarray, nT: np.ndarray, coef: np.ndarray, h: np.ndarray, tau_w: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """chi2 (N,) and the cone-projected force (3, N), joint frame, of samples given by rows.

        ``monoT`` (10, N) and ``mT`` (4, N): the monomials of their points; ``nT`` (3, N): their normals.

        The least-squares force ``f = G^{-1} b`` has ``chi2 = tau_w - b^T f``; a force ``p`` off it
        costs ``(p - f)^T G (p - f)`` more (``f`` minimises the quadratic), so a sample whose ``f``
        leaves the cone adds that for its projection. Compiled where numba is (:func:`jit`), else
        numpy's (:meth:`fit_numpy`).
        """
        if _KERNEL is None:
            return self.fit_numpy(monoT, mT, nT, coef, h, tau_w)
        n = monoT.shape[1]
        chi = np.empty(n)
        out = np.empty((3, n))
        _KERNEL(monoT, mT, nT, coef, h, float(tau_w), self.friction, chi, out)
        return chi, out

    def fit_numpy(
        self, monoT: np.ndarray, mT: np.ndarray, nT: np.ndarray, coef: np.ndarray, h: np.ndarray, tau_w: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`fit` in numpy: each line one call over every sample.

        On the 100-250 samples of a tracked neighbourhood a call's overhead (~1 us) is most of its cost.
        """
        g = coef.T @ monoT  # G's distinct entries g00, g01, g02, g11, g12, g22
        b = h.T @ mT
        gg = g[_COF]  # (4, 6, N): each cofactor's g[a], g[b], g[c], g[d]
        prod = gg[::2] * gg[1::2]
        c = prod[0] - prod[1]  # the cofactors c00, c01, c02, c11, c12, c22
        det = (g[:3] * c[:3]).sum(axis=0)
        f = (c[_FULL] * b).sum(axis=1) / det  # G^{-1} b = adj(G) b / det(G)
        chi = tau_w - (b * f).sum(axis=0)
        # friction cone around the inward normal -n: f = t + s n = t - fn n; inside where |t| <= mu fn
        s = (f * nT).sum(axis=0)
        t = f - s * nT
        tn = np.sqrt((t * t).sum(axis=0))
        mu = self.friction
        out = tn + mu * s > 0.0
        if not out.any():
            return chi, f
        # outside: the projection onto the cone, p = cc (mu t / |t| - n), cc = max(fn + mu |t|, 0) / (1 + mu^2)
        cc = np.maximum(mu * tn - s, 0.0) * (1.0 / (1.0 + mu * mu))
        p = np.where(out, cc * (mu / np.maximum(tn, 1e-300) * t - nT), f)
        d = p - f
        dd = d[_ROWS]  # (2, 6, N): d_i, d_j of G's distinct entries (i, j)
        chi += (self._twice * g * (dd[0] * dd[1])).sum(axis=0)
        return chi, p
