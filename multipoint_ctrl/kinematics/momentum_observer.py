"""MomentumObserver: the external joint torque from measured q, v and the applied torque (Pinocchio).

The generalized-momentum residual observer (De Luca and Mattone, ICRA 2005; Haddadin, De Luca and
Albu-Schaeffer, T-RO 2017, section IV). With the arm's dynamics
``M(q) v' + C(q, v) v + g(q) = tau + tau_ext`` and ``M' = C + C^T``, the generalized momentum
``p = M(q) v`` obeys ``p' = tau + tau_ext + C^T(q, v) v - g(q)``. The residual

    r(t) = K_O (p(t) - p(0) - integral_0^t (tau + C^T v - g + r) ds)

obeys ``r' = K_O (tau_ext - r)``: each joint's ``r`` is ``tau_ext`` through a first-order low-pass
of time constant ``1 / K_O``. After a step of ``tau_ext`` it is within ``e^{-K_O t}`` of it: 5 %
after ``3 / K_O`` (20 ms needs ``K_O >= 150 /s``), 1 % after ``4.6 / K_O``.

No acceleration and no inverse of ``M`` is needed. ``M v`` (RNEA with zero velocity and
acceleration ``v``, less gravity: the same as CRBA's ``M`` times ``v``), ``C``
(``computeCoriolisMatrix``) and ``g`` come from Pinocchio.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..core import validate as V
from ..errors import InputError, ShapeError
from .robot_model import RobotModel

__all__ = ["MomentumObserver"]

_F64 = np.dtype(np.float64)


class MomentumObserver:
    """The generalized-momentum residual ``r`` [N m]: an estimate of the external joint torque.

    Args:
        robot: the arm (its Pinocchio model is copied; the observer has its own data).
        gain: ``K_O`` [1/s], a positive scalar or one per joint: the bandwidth of each joint's
            estimate (``r' = K_O (tau_ext - r)``). A step of ``tau_ext`` is tracked to 5 % after
            ``3 / K_O``; noise on ``tau`` and ``v`` reaches ``r`` through the same low-pass, so a
            larger gain is faster and noisier.
        period: the sampling period ``T`` [s] of :meth:`update` (default 1 ms, a 1 kHz loop).

    Discrete time (period ``T``, samples ``k``): the integral is accumulated as

        I_k = I_{k-1} + T (tau_k + (beta_{k-1} + beta_k) / 2 + r_k),   beta = C^T(q, v) v - g(q)

    with ``tau_k`` the torque applied over ``(t_{k-1}, t_k]`` (a zero-order hold: the command sent at
    the previous tick) and ``r_k`` at the end of the step (backward Euler), so that

        r_k = (I + T K_O)^{-1} K_O (p_k - p_0 - I_{k-1} - T (tau_k + (beta_{k-1} + beta_k) / 2)).

    This is stable for any gain (the pole of each joint is ``1 / (1 + T K_O)``); the discrete step
    response after ``n`` ticks is ``1 - (1 + T K_O)^{-n}``, slightly slower than ``1 - e^{-K_O n T}``:
    to be within 5 % of a step after 20 ms at 1 kHz, ``K_O >= 162 /s`` (``150 /s`` in continuous
    time); 250 /s gives 1.2 %. The residual is ``tau_ext`` through exactly this filter, whatever
    the arm does (tested against Drake's generalized contact forces, impacts included).

    A non-finite reading is a sensor fault, never a NaN estimate: :meth:`update` sets :attr:`fault`
    to what was wrong and counts it in :attr:`fault_count`. A non-finite ``q`` or ``v`` holds the
    last estimate, and the next finite reading integrates over the whole gap; a non-finite ``tau``
    (``q`` and ``v`` finite) is replaced by the last finite one.

    Thread safety: none; one observer per loop.
    """

    def __init__(self, robot: RobotModel, gain: npt.ArrayLike, period: float = 1e-3) -> None:
        if not isinstance(robot, RobotModel):
            raise InputError(f"robot: expected a RobotModel, got {type(robot).__name__}")
        self.robot = robot
        self._model = pin.Model(robot.model)
        self._data = self._model.createData()
        n = robot.nv
        self.period = V.positive_scalar(period, "period")
        raw = V.as_float_array(gain, "gain")
        if raw.ndim == 0:
            k = np.full(n, float(raw))
        elif raw.shape == (n,):
            k = raw.astype(float, copy=True)
        else:
            raise ShapeError("gain", f"() or ({n},)", raw.shape)
        if not (np.all(np.isfinite(k)) and np.all(k > 0)):
            raise InputError(f"gain: expected positive finite values [1/s], got {k.tolist()}")
        self.gain = k
        self.gain.setflags(write=False)
        self._zero = np.zeros(n)
        self._shape = (n,)
        self._r = np.zeros(n)
        self._p0 = np.zeros(n)
        self._integral = np.zeros(n)
        self._beta = np.zeros(n)
        self._tau_last = np.zeros(n)
        self._started = False
        self._gap = 0  # ticks since the last finite reading
        #: What made the last :meth:`update` hold its estimate (None after a finite reading).
        self.fault: str | None = None
        #: How many updates held their estimate because of a non-finite reading.
        self.fault_count = 0

    @property
    def nv(self) -> int:
        """Number of joints."""
        return int(self._model.nv)

    @property
    def residual(self) -> np.ndarray:
        """The last estimate ``r`` [N m] (a copy), zero before the second :meth:`update`."""
        return self._r.copy()

    @property
    def started(self) -> bool:
        """True once :meth:`update` has taken its first finite reading (``p(0)``)."""
        return self._started

    def reset(self) -> None:
        """Forget every reading: the next finite :meth:`update` sets ``p(0)`` and returns ``r = 0``."""
        self._r[:] = 0.0
        self._integral[:] = 0.0
        self._tau_last[:] = 0.0
        self._started = False
        self._gap = 0
        self.fault = None

    def momentum(self, q: npt.ArrayLike, v: npt.ArrayLike) -> np.ndarray:
        """``p = M(q) v`` [kg m^2/s] (Pinocchio's RNEA at zero velocity, ``a = v``, less gravity)."""
        qa = self.robot.check_q(q)
        va = V.vector(v, "v", self.nv)
        return self._momentum_beta(qa, va)[0]

    def _momentum_beta(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(p, beta) = (M(q) v, C^T(q, v) v - g(q))``."""
        model, data = self._model, self._data
        qc = self.robot.configuration(q)
        g = pin.computeGeneralizedGravity(model, data, qc).copy()
        p = pin.rnea(model, data, qc, self._zero, v) - g  # RNEA(q, 0, a = v) = M(q) v + g(q)
        C = pin.computeCoriolisMatrix(model, data, qc, v)
        return p, C.T @ v - g

    def _reading(self, value: npt.ArrayLike, name: str) -> np.ndarray | None:
        """``value`` as a float vector of ``nv`` entries; None if non-finite (a fault); ShapeError if misshapen."""
        if type(value) is np.ndarray and value.dtype == _F64 and value.shape == self._shape:
            arr = value  # (the per-tick case: no conversion)
        else:
            arr = V.as_float_array(value, name)
            if arr.shape != self._shape:
                raise ShapeError(name, f"({self._shape[0]},)", arr.shape)
        if not math.isfinite(sum(arr.tolist())):
            bad = int(np.count_nonzero(~np.isfinite(arr)))
            self.fault = f"{name}: {bad} NaN or infinite entries; estimate held"
            return None
        return arr

    def update(self, q: npt.ArrayLike, v: npt.ArrayLike, tau: npt.ArrayLike) -> np.ndarray:
        """Take one reading and return the new estimate ``r`` [N m] (a copy).

        Args:
            q: measured joint angles [rad] (``nv``).
            v: measured joint velocities [rad/s] (``nv``).
            tau: the joint torque the actuators applied over the period that ends now [N m]
                (``nv``): the command of the previous tick in a zero-order-hold loop, or the
                measured joint torque. Gravity included if the robot compensates it itself (the
                arm's total actuator torque is what enters the dynamics).

        Returns:
            ``r``: zero at the first reading (it sets ``p(0)``), then ``tau_ext`` low-passed.

        Raises:
            ShapeError: an argument of the wrong shape (a programming error, not a sensor fault).
        """
        readings = (self._reading(q, "q"), self._reading(v, "v"), self._reading(tau, "tau"))
        qa, va, ta = readings
        if qa is None or va is None:
            self.fault_count += 1
            self._gap += 1
            return self._r.copy()
        if ta is None:  # q and v fine: keep the momentum's integral going with the last finite tau
            self.fault_count += 1
            ta = self._tau_last
        else:
            self.fault = None
        p, beta = self._momentum_beta(qa, va)
        if not self._started:
            self._p0, self._beta = p, beta
            self._integral[:] = 0.0
            self._r[:] = 0.0
            self._tau_last = ta.copy()
            self._started = True
            self._gap = 0
            return self._r.copy()
        dt = self.period * (self._gap + 1)
        k = self.gain
        partial = self._integral + dt * (ta + 0.5 * (self._beta + beta))
        r = k * (p - self._p0 - partial) / (1.0 + dt * k)
        self._integral = partial + dt * r
        self._r = r
        self._beta = beta
        self._tau_last = ta.copy()
        self._gap = 0
        return r.copy()

    def __repr__(self) -> str:
        g = self.gain
        gain = f"{g[0]:g}" if np.all(g == g[0]) else str(g.tolist())
        return f"MomentumObserver({self.robot.name!r}, gain={gain} /s, period={self.period:g} s)"
