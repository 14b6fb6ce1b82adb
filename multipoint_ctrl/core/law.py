"""The torque law of eq. (19) and its damping design, on plain arrays (numpy and scipy only).

Eq. (19) is written here as a restoring law, ``tau = -K_j (q - q_d) - B_j (v - v_d) (+ g(q))``: the
paper's sign convention is absorbed into ``dtheta = q_d - q``. :func:`impedance_torque` is the one
implementation; the Drake controller calls it at every evaluation. :func:`modal_damping` designs
``B_j`` from ``K_j`` and the joint-space inertia ``M(q)``.
"""

from __future__ import annotations

import math
import operator
from typing import Any

import numpy as np
import scipy.linalg

from ..errors import InputError, ShapeError
from . import validate as V

__all__ = [
    "impedance_torque",
    "impedance_torque_unchecked",
    "impedance_terms",
    "modal_damping",
    "modal_damping_unchecked",
    "clip_torque",
    "TorqueLimiter",
    "damping_matrix",
    "sampled_loop_radius",
    "largest_stable_period",
    "sampled_loop_check",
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
    _, tau, _, damping = impedance_terms(K, B, q, v, q_d, v_d)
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
    """The parts of eq. (19), unchecked: ``(d, K d, dv, B dv)``, ``d = q_d - q``, ``dv = v - v_d``.

    The torque is ``K d - B dv (+ g)``; the energy tank reads the parts (the spring's deflection and
    torque, the damper's power ``dv^T B dv``). ``K d`` and ``B dv`` are new arrays. (``ndarray.dot``,
    not ``@``: for an arm's m ~ 10 joints, numpy's ``matmul`` costs twice ``dot``'s call overhead.)
    """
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

    Most ticks are within the limits. A norm over Python floats settles them in one call each
    (``math.hypot`` of the torque against the limit, ``math.dist`` to the last torque against the
    step: ``|x_i| <= |x|_2``), cheaper than numpy's per-call overhead for an arm's m ~ 10 joints.
    Unequal limits (a Panda's 87 and 12 N m) take the norm of ``x_i / limit_i`` against 1 instead.
    Where a norm is over, the test is exact per joint; the clipping is :func:`clip_torque`.
    """

    def __init__(self, limit: np.ndarray | None, max_step: np.ndarray | None) -> None:
        self.limit, self.max_step = limit, max_step
        self._L, self._Ls, self._invL = _bound(limit)
        self._S, self._Ss, self._invS = _bound(max_step)

    def check(self, t: list[float], tau: np.ndarray, previous: np.ndarray | None) -> bool:
        """Whether a limit acts on ``tau`` (``t``: ``tau.tolist()``, finite; ``previous``: the last tick's)."""
        L, inv = self._L, self._invL
        if L is not None:
            fine = math.hypot(*t) <= L if inv is None else math.hypot(*map(operator.mul, t, inv)) <= _SCALED_BOUND
            if not fine and _over(t, self._Ls):
                return True
        S, inv = self._S, self._invS
        if S is not None and previous is not None:
            p = previous.tolist()
            if inv is None and math.dist(t, p) <= S:
                return False
            step = [x - y for x, y in zip(t, p, strict=True)]
            if inv is not None and math.hypot(*map(operator.mul, step, inv)) <= _SCALED_BOUND:
                return False
            return _over(step, self._Ss)
        return False

    def clip(self, tau: np.ndarray, previous: np.ndarray | None) -> tuple[np.ndarray, bool, bool]:
        """:func:`clip_torque` with these limits: ``(tau, saturated, rate_saturated)``, exact per joint."""
        return clip_torque(tau, self.limit, previous, self.max_step)

    def apply(self, tau: np.ndarray, previous: np.ndarray | None) -> tuple[np.ndarray, bool, bool]:
        """``(tau, saturated, rate_saturated)``, ``tau`` clipped in place (``previous``: the last tick's)."""
        if self.check(tau.tolist(), tau, previous):
            return self.clip(tau, previous)
        return tau, False, False


#: a norm of ``x_i / limit_i`` at most this is within every limit: the quotients are within 2 ulps
_SCALED_BOUND = 1.0 - 8.0 * float(np.finfo(float).eps)


def _bound(limit: np.ndarray | None) -> tuple[float | None, list[float], list[float] | None]:
    """``(bound, limits, inverses)`` of :class:`TorqueLimiter`'s tests.

    The bound is the smallest limit less 4 ulps: ``math.hypot`` and ``math.dist`` are within an ulp
    of the norm, so a rounding can only send a tick to the exact test. The inverses of unequal
    limits scale their norm test instead (None where the limits are equal).
    """
    if limit is None:
        return None, [], None
    bound = float(limit.min()) * (1.0 - 4.0 * float(np.finfo(float).eps))
    inverses = None if np.all(limit == limit[0]) else (1.0 / limit).tolist()
    return bound, limit.tolist(), inverses


def _over(x: list[float], limits: list[float]) -> bool:
    """Whether some ``|x_i| > limits_i`` (exact)."""
    return any(a > b or a < -b for a, b in zip(x, limits, strict=True))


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


def sampled_loop_radius(K: np.ndarray, B: np.ndarray, M: np.ndarray, period: float) -> float:
    """The spectral radius of the sampled loop about its set-point, linearised: below 1 it is stable.

    The arm ``M ddx = tau`` (``M`` the joint-space inertia at the set-point, gravity compensated),
    the torque ``tau = -K x - B v`` sampled every ``period`` and held (zero-order hold). Over one
    period, exactly: ``x+ = (I - T^2/2 M^-1 K) x + (T I - T^2/2 M^-1 B) v`` and ``v+ = -T M^-1 K x
    + (I - T M^-1 B) v``. A radius above 1 is a loop that diverges at that period, whatever the
    continuous law's stability: a stiff or strongly damped joint on a light link needs a shorter one.

    Args:
        K: the joint stiffness (m x m) [N m/rad].
        B: the joint damping (m x m) [N m s/rad].
        M: the joint-space inertia (m x m) [kg m^2], symmetric positive definite.
        period: the sampling period [s], positive.
    """
    m = K.shape[0]
    T = float(period)
    MK, MB = np.split(scipy.linalg.solve(M, np.hstack([K, B]), assume_a="pos"), 2, axis=1)
    eye = np.eye(m)
    step = np.block([[eye - 0.5 * T * T * MK, T * eye - 0.5 * T * T * MB], [-T * MK, eye - T * MB]])
    return float(np.max(np.abs(np.linalg.eigvals(step))))


def largest_stable_period(K: np.ndarray, B: np.ndarray, M: np.ndarray, period: float) -> float:
    """The largest period up to ``period`` whose linearised sampled loop is stable [s].

    A bisection on :func:`sampled_loop_radius` = 1, to 1 %; ``period`` itself where that is stable.
    """
    if sampled_loop_radius(K, B, M, period) <= 1.0:
        return float(period)
    lo, hi = 0.0, float(period)
    while hi - lo > 0.01 * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if sampled_loop_radius(K, B, M, mid) <= 1.0 else (lo, mid)
    return lo


def sampled_loop_check(K: np.ndarray, B: np.ndarray, M: np.ndarray, period: float) -> tuple[float, str | None]:
    """``(radius, problem)``: :func:`sampled_loop_radius`, and what to say where it is above 1 (else None)."""
    radius = sampled_loop_radius(K, B, M, period)
    if radius <= 1.0:
        return radius, None
    stable = largest_stable_period(K, B, M, period)
    what = (
        f"the sampled loop diverges at its set-point at {period * 1e3:g} ms (spectral radius {radius:.6g} of the "
        "loop linearised with its K, B and M)"
    )
    if stable < 1e-6 * period:  # no period is: a mode without damping gains the hold's energy every tick
        return radius, f"{what}, at any period: some mode has no damping"
    return radius, (
        f"{what}; it is stable below about {stable * 1e3:.3g} ms: shorten the period, or soften or undamp "
        "the joints of light links"
    )
