"""Torque and torque-rate limits of a control tick: clip the law's torque, and say which limit acted.

:func:`clip_torque` is the exact rule; :class:`TorqueLimiter` fixes the limits once and settles the
ticks no limit touches with one norm each (the per-tick path).
"""

from __future__ import annotations

import math
import operator

import numpy as np

__all__ = ["clip_torque", "TorqueLimiter"]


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
