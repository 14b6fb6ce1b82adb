"""The torque law of eq. (19) and its damping design, on plain arrays (numpy and scipy only).

Eq. (19) is written here as a restoring law, ``tau = -K_j (q - q_d) - B_j (v - v_d) (+ g(q))``: the
paper's sign convention is absorbed into ``dtheta = q_d - q``. :func:`impedance_torque` is the one
implementation; the Drake controller calls it at every evaluation. :func:`modal_damping` designs
``B_j`` from ``K_j`` and the joint-space inertia ``M(q)``.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from ..errors import ShapeError
from . import validate as V

__all__ = [
    "impedance_torque",
    "impedance_torque_unchecked",
    "modal_damping",
    "modal_damping_unchecked",
    "clip_torque",
    "TorqueLimiter",
]


def impedance_torque(
    K: np.ndarray,
    B: np.ndarray | float,
    q: np.ndarray,
    v: np.ndarray,
    q_d: np.ndarray,
    gravity: np.ndarray | None = None,
    v_d: np.ndarray | None = None,
) -> np.ndarray:
    """Eq. (19) as a restoring law: ``tau = -K (q - q_d) - B (v - v_d) (+ g)`` [N m].

    Args:
        K: joint stiffness ``K_j`` (m x m) [N m/rad].
        B: joint damping ``B_j`` (m x m) [N m s/rad], or a float ``b`` for ``b I``.
        q: measured joint positions (m,) [rad].
        v: measured joint velocities (m,) [rad/s].
        q_d: the equilibrium or desired positions (m,) [rad].
        gravity: ``g(q)`` (m,) [N m] to add, or None.
        v_d: desired velocities (m,) [rad/s]; None is zero.

    Returns:
        A new array (m,) [N m].

    Raises:
        ShapeError: ``q``, ``v``, ``q_d`` (or ``v_d``, ``gravity``) do not have ``K``'s size.
    """
    m = K.shape[0]
    for name, a in (("q", q), ("v", v), ("q_d", q_d), ("v_d", v_d), ("gravity", gravity)):
        if a is not None and np.shape(a) != (m,):
            raise ShapeError(name, f"({m},)", np.shape(a))
    return impedance_torque_unchecked(K, B, q, v, q_d, gravity, v_d)


def impedance_torque_unchecked(
    K: np.ndarray,
    B: np.ndarray | float,
    q: np.ndarray,
    v: np.ndarray,
    q_d: np.ndarray,
    gravity: np.ndarray | None = None,
    v_d: np.ndarray | None = None,
) -> np.ndarray:
    """:func:`impedance_torque` without the size checks (float arrays of one size): the per-step path."""
    tau: np.ndarray = K @ (q_d - q)  # = -K (q - q_d), exactly
    dv = v if v_d is None else v - v_d
    if isinstance(B, float):
        tau -= B * dv
    else:
        tau -= B @ dv
    if gravity is not None:
        tau += gravity
    return tau


def modal_damping(K: np.ndarray, M: np.ndarray, zeta: float) -> np.ndarray:
    """Damping ``B`` that gives every mode of ``M ddq + B dq + K q = 0`` the damping ratio ``zeta``.

    Double diagonalisation: with ``K Phi = M Phi Lambda`` and ``Phi^T M Phi = I``,
    ``B = M Phi diag(2 zeta sqrt(lambda_k)) Phi^T M`` (so ``Phi^T B Phi = diag(2 zeta omega_k)``).

    Args:
        K: symmetric positive definite stiffness (m x m) [N m/rad].
        M: symmetric positive definite inertia (m x m) [kg m^2].
        zeta: the damping ratio, positive.

    Returns:
        ``B`` (m x m) [N m s/rad], symmetric.
    """
    zeta = V.positive_scalar(zeta, "zeta")
    M = V.matrix(M, "M")
    M = V.symmetric_psd(M, "M", M.shape[0], definite=True)
    K = V.symmetric_psd(K, "K", M.shape[0], definite=False)
    lam, Phi = scipy.linalg.eigh(K, M)
    return _from_modes(lam, Phi, M, zeta)


def modal_damping_unchecked(K: np.ndarray, M: np.ndarray, zeta: float) -> np.ndarray:
    """:func:`modal_damping` without argument checks (finite ``K``, ``M`` and ``zeta > 0`` assumed).

    The per-step path of a controller that designs ``B_j`` at every evaluation.
    """
    lam, Phi = scipy.linalg.eigh(K, M, check_finite=False)
    return _from_modes(lam, Phi, M, zeta)


def _from_modes(lam: np.ndarray, Phi: np.ndarray, M: np.ndarray, zeta: float) -> np.ndarray:
    MPhi = M @ Phi
    B: np.ndarray = (MPhi * (2.0 * zeta * np.sqrt(np.maximum(lam, 0.0)))) @ MPhi.T
    B += B.T
    B *= 0.5
    return B


def clip_torque(
    tau: np.ndarray, limit: np.ndarray | None, previous: np.ndarray | None = None, max_step: np.ndarray | None = None
) -> tuple[np.ndarray, bool, bool]:
    """``(tau, saturated, rate_saturated)``: ``tau`` within ``+-limit``, then within ``previous +- max_step``.

    Args:
        tau: the torque the law asks for (m,) [N m]; modified in place and returned.
        limit: per-joint torque limits (m,) [N m], or None.
        previous: the torque of the last tick (m,), within ``limit``; needed with ``max_step``.
        max_step: per-joint change allowed per tick (m,) [N m] (the rate limit times the period), or None.

    The result always respects ``limit``; it respects the rate limit as well wherever ``previous``
    is within ``limit`` (else the torque limit wins: the torque comes back inside at once). The
    checks run on Python floats (for an arm's m ~ 10 joints one pass over a list is cheaper than
    numpy's per-call overhead); numpy clips.
    """
    saturated = rate_saturated = False
    t = tau.tolist()
    if limit is not None and any(x > L or x < -L for x, L in zip(t, limit.tolist(), strict=True)):
        saturated = True
        np.clip(tau, -limit, limit, out=tau)
        t = tau.tolist()
    if max_step is not None and previous is not None:
        steps = zip(t, previous.tolist(), max_step.tolist(), strict=True)
        if any(x - p > S or p - x > S for x, p, S in steps):
            rate_saturated = True
            np.clip(tau, previous - max_step, previous + max_step, out=tau)
            if limit is not None:  # a previous torque outside the limit: the limit wins
                np.clip(tau, -limit, limit, out=tau)
    return tau, saturated, rate_saturated


class TorqueLimiter:
    """:func:`clip_torque` with its limits fixed once: the per-tick path of a sampled loop.

    Args:
        limit: per-joint torque limits (m,) [N m], or None.
        max_step: per-joint change allowed per tick (m,) [N m], or None.

    Most ticks are within the limits: a sufficient test against the smallest limit and step
    (``max``/``min`` over Python floats, cheaper than numpy's per-call overhead for an arm's m ~ 10
    joints) settles them; the others go through :func:`clip_torque`, exact per joint.
    """

    def __init__(self, limit: np.ndarray | None, max_step: np.ndarray | None) -> None:
        self.limit, self.max_step = limit, max_step
        self._L = None if limit is None else float(limit.min())
        self._S = None if max_step is None else float(max_step.min())

    def apply(self, tau: np.ndarray, previous: np.ndarray | None) -> tuple[np.ndarray, bool, bool]:
        """``(tau, saturated, rate_saturated)``, ``tau`` clipped in place (``previous``: the last tick's)."""
        L, S = self._L, self._S
        if L is not None:
            t = tau.tolist()
            if max(t) > L or min(t) < -L:
                return clip_torque(tau, self.limit, previous, self.max_step)
        if S is not None and previous is not None:
            d = (tau - previous).tolist()
            if max(d) > S or min(d) < -S:
                return clip_torque(tau, self.limit, previous, self.max_step)
        return tau, False, False
