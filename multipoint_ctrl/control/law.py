"""The impedance terms of eq. (19) and the design of its damping, on plain arrays (numpy and scipy).

Eq. (19) is written here as a restoring law, ``tau = -K_j (q - q_d) - B_j (v - v_d) (+ g(q))``: the
paper's sign convention is absorbed into ``dtheta = q_d - q``. :func:`impedance_torque` and
:func:`impedance_terms` check their arguments' sizes; :class:`ModalDamping` fixes the damping ratio
once and designs ``B_j`` from ``K_j`` and the joint-space inertia ``M(q)`` at every call (the path of
a controller that designs it per tick); :func:`modal_damping` is the same with every argument checked.
:func:`damping_matrix` turns a user's damping (scalar, diagonal or matrix) into ``B_j``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.linalg

from ..core import validate as V
from ..errors import InputError, ShapeError

__all__ = ["impedance_torque", "impedance_terms", "modal_damping", "ModalDamping", "damping_matrix"]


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
    _check_sizes(K, q=q, v=v, q_d=q_d, v_d=v_d, gravity=gravity)
    _, tau, _, damping = _terms(K, B, q, v, q_d, v_d)
    tau -= damping
    if gravity is not None:
        tau += gravity
    return tau


def impedance_terms(
    K: np.ndarray,
    B: np.ndarray | float,
    q: np.ndarray,
    v: np.ndarray,
    q_d: np.ndarray,
    v_d: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The parts of eq. (19): ``(d, K d, dv, B dv)``, ``d = q_d - q`` [rad], ``dv = v - v_d`` [rad/s].

    The torque is ``K d - B dv (+ g)`` [N m]; an energy tank reads the parts (the spring's
    deflection and torque, the damper's power ``dv^T B dv``). Arguments as :func:`impedance_torque`.

    Raises:
        ShapeError: a vector does not have ``K``'s size.
    """
    _check_sizes(K, q=q, v=v, q_d=q_d, v_d=v_d)
    return _terms(K, B, q, v, q_d, v_d)


def _check_sizes(K: np.ndarray, **vectors: np.ndarray | None) -> None:
    if np.ndim(K) != 2 or K.shape[0] != K.shape[1]:
        raise ShapeError("K", "(m, m)", np.shape(K))
    m = K.shape[0]
    for name, a in vectors.items():
        if a is not None and np.shape(a) != (m,):
            raise ShapeError(name, f"({m},)", np.shape(a))


def _terms(
    K: np.ndarray, B: np.ndarray | float, q: np.ndarray, v: np.ndarray, q_d: np.ndarray, v_d: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    # (ndarray.dot, not @: for an arm's m ~ 10 joints numpy's matmul costs twice dot's call overhead)
    d = q_d - q
    spring: np.ndarray = K.dot(d)
    dv = v if v_d is None else v - v_d
    damping: np.ndarray = B * dv if isinstance(B, float) else B.dot(dv)
    return d, spring, dv, damping


def modal_damping(K: np.ndarray, M: np.ndarray, zeta: float) -> np.ndarray:
    """Damping ``B`` that gives every mode of ``M ddq + B dq + K q = 0`` the damping ratio ``zeta``.

    Double diagonalisation: with ``K Phi = M Phi Lambda`` and ``Phi^T M Phi = I``,
    ``B = M Phi diag(2 zeta sqrt(lambda_k)) Phi^T M`` (so ``Phi^T B Phi = diag(2 zeta omega_k)``).

    Args:
        K: symmetric positive semidefinite stiffness (m x m) [N m/rad].
        M: symmetric positive definite inertia (m x m) [kg m^2].
        zeta: the damping ratio, positive.

    Returns:
        ``B`` (m x m) [N m s/rad], symmetric.

    Raises:
        InputError: a matrix that is not finite, symmetric, (semi)definite or of one size; ``zeta <= 0``.
    """
    design = ModalDamping(zeta)
    M = V.matrix(M, "M")
    M = V.symmetric_psd(M, "M", M.shape[0], definite=True)
    K = V.symmetric_psd(K, "K", M.shape[0], definite=False)
    return design(K, M)


class ModalDamping:
    """:func:`modal_damping` with its ratio fixed: the design of ``B_j(q)`` at every tick.

    Args:
        zeta: the damping ratio, positive.

    A call takes ``K`` and ``M`` as the model gives them (symmetric, of one size) and checks no
    more than scipy's ``eigh`` does (it raises ``LinAlgError`` where ``M`` is not positive
    definite); a ``K`` with NaN entries gives a ``B`` with NaN entries, which the caller tests.
    """

    def __init__(self, zeta: float) -> None:
        self.zeta = V.positive_scalar(zeta, "zeta")

    def __call__(self, K: np.ndarray, M: np.ndarray) -> np.ndarray:
        """``B`` (m x m) [N m s/rad] for ``K`` [N m/rad] and ``M`` [kg m^2]."""
        lam, Phi = scipy.linalg.eigh(K, M, check_finite=False)
        MPhi = M @ Phi
        B: np.ndarray = (MPhi * (2.0 * self.zeta * np.sqrt(np.maximum(lam, 0.0)))) @ MPhi.T
        B += B.T
        B *= 0.5
        return B

    def __repr__(self) -> str:
        return f"ModalDamping(zeta={self.zeta!r})"


def damping_matrix(damping: Any, m: int) -> tuple[np.ndarray, float | None]:
    """``(B, b)``: the damping matrix [N m s/rad], and the scalar ``b`` where it is ``b I``."""
    arr = V.as_float_array(damping, "damping")
    if arr.ndim == 0:
        b = float(arr)
        if not math.isfinite(b) or b < 0.0:
            raise InputError(f"damping: expected a non-negative finite number [N m s/rad], got {b!r}")
        return b * np.eye(m), b
    if arr.ndim == 1:
        d = V.vector(arr, "damping", m)
        if np.any(d < 0.0):
            raise InputError(f"damping: expected non-negative diagonal entries [N m s/rad], got {d.tolist()}")
        return np.diag(d), None
    if arr.ndim == 2:
        return np.array(V.symmetric_psd(arr, "damping", m, definite=False)), None
    raise InputError(f"damping: expected a scalar, a ({m},) vector or a ({m}, {m}) matrix, got shape {arr.shape}")
