"""Whether a sampled loop holds at its set-point: the spectral radius of the linearised loop.

A torque computed every ``T`` seconds and held in between adds energy of its own (an effective
negative damping of about ``K T / 2``): a stiff or strongly damped joint on a light link needs a
short period. What the robot does to the torque after the controller adds more: a first-order
low-pass filter against the last applied torque (libfranka's ``lowpassFilter``, which
drake-franka-driver turns on at 30 Hz in torque mode) and ticks of transport delay (the driver
applies the command that had arrived when it read the robot's state: the answer to the previous
status). :func:`sampled_loop_check` says so when a controller is built, with what would make the
loop stable: the largest stable period (:func:`largest_stable_period`), damping
(:func:`largest_stable_damping`), or the loop without the filter.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

__all__ = [
    "sampled_loop_radius",
    "largest_stable_period",
    "largest_stable_damping",
    "sampled_loop_check",
    "low_pass_gain",
]


def low_pass_gain(period: float, low_pass_freq: float | None) -> float:
    """The gain of libfranka's first-order filter at ``period`` [s] and cutoff ``low_pass_freq`` [Hz].

    libfranka's ``lowpassFilter(sample_time, y, y_last, fc)`` (src/lowpass_filter.cpp) returns
    ``a y + (1 - a) y_last`` with ``a = T / (T + 1 / (2 pi fc))``: 0.1586 at 1 kHz and 30 Hz. None is
    no filter (gain 1).
    """
    if low_pass_freq is None:
        return 1.0
    return float(period / (period + 1.0 / (2.0 * math.pi * low_pass_freq)))


def _step_matrix(
    K: np.ndarray, B: np.ndarray, M: np.ndarray, period: float, low_pass_freq: float | None, delay: int
) -> np.ndarray:
    """The loop's one-tick map on ``[x; v; a_prev; c_{k-1}; ...; c_{k-delay}]`` (module docstring)."""
    m = K.shape[0]
    T = float(period)
    a = low_pass_gain(T, low_pass_freq)
    Minv = scipy.linalg.solve(M, np.eye(m), assume_a="pos")
    eye = np.eye(m)
    n = 3 * m + delay * m
    C = np.zeros((m, n))  # the command computed at this tick: c_k = -K x_k - B v_k
    C[:, :m], C[:, m : 2 * m] = -K, -B
    if delay == 0:
        used = C
    else:  # the command computed `delay` ticks ago
        used = np.zeros((m, n))
        used[:, n - m :] = eye
    prev = np.zeros((m, n))
    prev[:, 2 * m : 3 * m] = eye
    applied = a * used + (1.0 - a) * prev  # the filter against the last applied torque
    step = np.zeros((n, n))
    # the arm M ddx = tau with the applied torque held over the tick (zero-order hold), exactly
    step[:m, :m], step[:m, m : 2 * m] = eye, T * eye
    step[m : 2 * m, m : 2 * m] = eye
    step[:m] += 0.5 * T * T * Minv @ applied
    step[m : 2 * m] += T * Minv @ applied
    step[2 * m : 3 * m] = applied
    if delay > 0:
        step[3 * m : 4 * m] = C
        for j in range(1, delay):
            step[3 * m + j * m : 4 * m + j * m, 2 * m + j * m : 3 * m + j * m] = eye
    return step


def sampled_loop_radius(
    K: np.ndarray,
    B: np.ndarray,
    M: np.ndarray,
    period: float,
    *,
    low_pass_freq: float | None = None,
    delay: int = 0,
) -> float:
    """The spectral radius of the sampled loop about its set-point, linearised: below 1 it is stable.

    The arm ``M ddx = tau`` (``M`` the joint-space inertia at the set-point, gravity compensated);
    the controller computes ``c_k = -K x_k - B v_k`` every ``period``; the robot applies
    ``a_k = alpha c_{k-delay} + (1 - alpha) a_{k-1}`` (its filter, :func:`low_pass_gain`; ``alpha =
    1`` without one) and holds it over the tick (zero-order hold, exact: ``x+ = x + T v + T^2/2
    M^-1 a``, ``v+ = v + T M^-1 a``). A rate limit is not in it: it does not act on a small
    motion. A radius above 1 is a loop that diverges, whatever the continuous law's stability.

    Args:
        K: the joint stiffness (m x m) [N m/rad].
        B: the joint damping (m x m) [N m s/rad].
        M: the joint-space inertia (m x m) [kg m^2], symmetric positive definite.
        period: the sampling period [s], positive.
        low_pass_freq: the cutoff [Hz] of the robot's filter against the last applied torque; None: none.
        delay: the ticks between the state a command is computed from and the tick it is applied at.
    """
    step = _step_matrix(K, B, M, period, low_pass_freq, int(delay))
    return float(np.max(np.abs(np.linalg.eigvals(step))))


def largest_stable_period(
    K: np.ndarray,
    B: np.ndarray,
    M: np.ndarray,
    period: float,
    *,
    low_pass_freq: float | None = None,
    delay: int = 0,
) -> float:
    """The largest period up to ``period`` whose linearised sampled loop is stable [s].

    A bisection on :func:`sampled_loop_radius` = 1, to 1 %, with the same filter cutoff and the same
    ticks of delay; ``period`` itself where that is stable.
    """
    if sampled_loop_radius(K, B, M, period, low_pass_freq=low_pass_freq, delay=delay) <= 1.0:
        return float(period)
    lo, hi = 0.0, float(period)
    while hi - lo > 0.01 * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (
            (mid, hi)
            if sampled_loop_radius(K, B, M, mid, low_pass_freq=low_pass_freq, delay=delay) <= 1.0
            else (lo, mid)
        )
    return lo


def largest_stable_damping(
    K: np.ndarray,
    B: np.ndarray,
    M: np.ndarray,
    period: float,
    *,
    low_pass_freq: float | None = None,
    delay: int = 0,
) -> float | None:
    """The largest factor ``s`` in (0, 1] for which the loop with damping ``s B`` is stable, or None.

    With a filter or a delay, damping acts late and too much of it drives the loop; too little
    leaves the hold's energy: the stable factors are a window, if any. A scan of ``s`` from 1 down
    to 1e-3 (60 steps, geometric) finds its top, which a bisection places to 1 %.
    """

    def stable(s: float) -> bool:
        return sampled_loop_radius(K, s * B, M, period, low_pass_freq=low_pass_freq, delay=delay) <= 1.0

    if stable(1.0):
        return 1.0
    grid = np.geomspace(1.0, 1e-3, 60)
    for hi, lo in zip(grid[:-1], grid[1:], strict=True):
        if stable(float(lo)):
            lo, hi = float(lo), float(hi)
            while hi - lo > 0.01 * lo:
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if stable(mid) else (lo, mid)
            return lo
    return None


def sampled_loop_check(
    K: np.ndarray,
    B: np.ndarray,
    M: np.ndarray,
    period: float,
    *,
    low_pass_freq: float | None = None,
    delay: int = 0,
) -> tuple[float, str | None]:
    """``(radius, problem)``: :func:`sampled_loop_radius`, and what to say where it is above 1 (else None).

    The problem says what would make the loop stable: the loop without the robot's filter, a
    damping scaled down (:func:`largest_stable_damping`), a shorter period
    (:func:`largest_stable_period`), or that no period is (a mode without damping).
    """
    radius = sampled_loop_radius(K, B, M, period, low_pass_freq=low_pass_freq, delay=delay)
    if radius <= 1.0:
        return radius, None
    path = []
    if low_pass_freq is not None:
        path.append(f"the robot's {low_pass_freq:g} Hz low-pass filter")
    if delay:
        path.append(f"{int(delay)} tick{'s' if delay != 1 else ''} of delay")
    what = (
        f"the sampled loop diverges at its set-point at {period * 1e3:g} ms (spectral radius {radius:.6g} of the "
        f"loop linearised with its K, B and M{' and ' + ' and '.join(path) if path else ''})"
    )
    fixes = []
    if low_pass_freq is not None:
        unfiltered = sampled_loop_radius(K, B, M, period, delay=int(delay))
        if unfiltered <= 1.0:
            fixes.append(
                f"it is stable without the filter (radius {unfiltered:.6g}: actuation_low_pass=None; "
                "drake-franka-driver: --low_pass_freq=1000)"
            )
    s = largest_stable_damping(K, B, M, period, low_pass_freq=low_pass_freq, delay=delay)
    if s is not None:
        b = float(B[0, 0])
        if np.array_equal(B, b * np.eye(B.shape[0])):
            fixes.append(f"it is stable with a damping of at most {s * b:.3g} N m s/rad (B_j = b I)")
        else:
            fixes.append(f"it is stable with the damping B_j scaled by at most {s:.3g}")
    stable = largest_stable_period(K, B, M, period, low_pass_freq=low_pass_freq, delay=delay)
    if stable < 1e-6 * period:  # no period is: a mode without damping gains the hold's energy every tick
        if not fixes:
            return radius, f"{what}, at any period: some mode has no damping"
        fixes.append("no shorter period is stable")
    else:
        fixes.append(
            f"it is stable below about {stable * 1e3:.3g} ms: shorten the period, or soften or undamp the "
            "joints of light links"
        )
    return radius, f"{what}; " + "; ".join(fixes)
