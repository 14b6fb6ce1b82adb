"""Whether a sampled loop holds at its set-point: the spectral radius of the linearised zero-order hold.

A torque computed every ``T`` seconds and held in between adds energy of its own (an effective
negative damping of about ``K T / 2``): a stiff or strongly damped joint on a light link needs a
short period. :func:`sampled_loop_check` says so when a controller is built, with the largest
period that would be stable (:func:`largest_stable_period`).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

__all__ = ["sampled_loop_radius", "largest_stable_period", "sampled_loop_check"]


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
