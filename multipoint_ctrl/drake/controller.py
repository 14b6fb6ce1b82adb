"""MultiPointComplianceController: the multi-point compliance law (eq. 19) as a Drake LeafSystem.

Thin by design: it turns the ``estimated_state`` (and optional ``desired_state``) port into arrays,
asks :class:`~multipoint_ctrl.MultiPointCompliance` for ``K_j(q)`` (and Pinocchio for ``M(q)``,
``g(q)``) and :func:`~multipoint_ctrl.core.law.impedance_torque` for
``tau = -K_j (q - q_d) - B_j (v - v_d) (+ g(q))``. Everything an evaluation computes is a fresh value
or lives in the Context, so one controller may be evaluated on several Contexts at once.
"""

from __future__ import annotations

import math
import threading
import weakref
from collections.abc import Callable
from typing import Any, cast

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import (
    BasicVector,
    CacheEntry,
    Context,
    InputPort,
    LeafSystem,
    OutputPort,
    ValueProducer,
)

from ..core import validate as V
from ..core.law import impedance_torque, modal_damping, modal_damping_unchecked
from ..errors import InputError
from ..kinematics.multipoint import MultiPointCompliance
from .diagnostics import ControllerDiagnostics
from .plant import JointMap

__all__ = ["MultiPointComplianceController", "DEFAULT_DAMPING", "GAINS"]

#: Default joint damping ``B_j = 1.0 I`` [N m s/rad]. A constant ``B_j``, the same whatever the
#: stiffness, so that two controllers that differ in ``K_j`` only (multi-point control and its
#: active stiffness baseline) are compared with the same damping, as the paper does. On the paper's
#: six-link arm at ``q_c`` it gives modal damping ratios of 0.66-7.5 with the multi-point ``K_j``
#: and 0.55-1.8 with the active-stiffness ``K_j`` (null compliance 0.1): every mode at least
#: moderately damped. ``damping_ratio`` designs ``B_j`` from ``K_j`` and ``M(q)`` instead.
DEFAULT_DAMPING = 1.0

#: The accepted values of ``gains``.
GAINS = ("every_step", "fixed")

#: The per-state part of the law: ``(K_j, B_j, g)``, with ``B_j`` a matrix or a float ``b`` (``b I``)
#: and ``g`` None without gravity compensation. A new tuple per state, never modified.
_Gains = tuple[np.ndarray, "np.ndarray | float", "np.ndarray | None"]

# One lock per MultiPointCompliance: its kinematics (one Pinocchio Data per model) serve one call at a
# time, so the controllers that share it take turns for the calls into it.
_KINEMATICS_LOCKS: weakref.WeakKeyDictionary[MultiPointCompliance, threading.Lock] = weakref.WeakKeyDictionary()
_KINEMATICS_LOCKS_GUARD = threading.Lock()


def _kinematics_lock(mp: MultiPointCompliance) -> threading.Lock:
    with _KINEMATICS_LOCKS_GUARD:
        lock = _KINEMATICS_LOCKS.get(mp)
        if lock is None:
            lock = _KINEMATICS_LOCKS[mp] = threading.Lock()
        return lock


class MultiPointComplianceController(LeafSystem):
    """Joint torque of multi-point compliance control, eq. (19) written as a restoring law.

    ``tau = -K_j(q) (q - q_c) - B_j (v - v_c) + [g(q)]`` [N m], where ``K_j = C_j^{-1}`` is the joint
    stiffness that :meth:`MultiPointCompliance.solve` gives (eq. 14-16), ``q_c`` the equilibrium
    (``v_c = 0``), or the ``desired_state`` input when that port is declared.

    The per-state part (``K_j(q)``, ``B_j(q)`` with ``damping_ratio``, ``g(q)``) depends on
    ``estimated_state`` only. With a ``desired_state`` port it is kept in a cache entry of its own,
    so that a new desired state does not solve again; without one the ``actuation`` output depends on
    ``estimated_state`` alone and its own cache entry keeps it.

    Args:
        mp: the arm and its compliance points.
        q_equilibrium: the equilibrium ``q_c`` (m,) [rad]; ``K_j(q_c)`` must exist (it is the
            fallback, and the gains of ``gains="fixed"``).
        damping: ``B_j`` [N m s/rad]: a non-negative scalar (times identity), a vector (its
            diagonal) or a symmetric positive semidefinite m x m matrix; default
            :data:`DEFAULT_DAMPING` (1.0 I). Not together with ``damping_ratio``.
        gains: ``"every_step"``: ``K_j(q)`` from ``J(q)`` at every evaluation (the method on a moving
            arm); ``"fixed"``: ``K_j(q_c)`` computed once.
        gravity_compensation: add Pinocchio's ``g(q)``.
        damping_ratio: ``zeta`` > 0: ``B_j = modal_damping(K_j, M, zeta)`` (every mode of
            ``M ddq + B dq + K dq = 0`` gets ratio ``zeta``) with Pinocchio's ``M``; at every
            evaluation from ``K_j(q)`` and ``M(q)`` with ``gains="every_step"``, once at ``q_c``
            with ``"fixed"``.
        desired_state_port: declare a ``desired_state`` input ``[q_d; v_d]`` (a moving
            equilibrium): ``tau = -K_j(q) (q - q_d) - B_j (v - v_d) + [g(q)]``; ``K_j`` still
            comes from the measured ``q`` (``"every_step"``) or from ``q_equilibrium`` (``"fixed"``).
        plant: the finalized MultibodyPlant the controller drives. Its state is then the
            ``estimated_state`` (and ``desired_state``) layout and its actuators the ``actuation``
            order; joints are matched by name. Without it the ports are ``[q; v]`` (2m) and
            ``actuation`` (m) in the order of ``mp.robot``'s ``q``; that is Drake's order for the
            bundled planar arms and the Panda (joints and actuators follow the URDF's chain).

    Fallback: where ``K_j(q)`` cannot be had (the solve raises, ``K_joint`` is None, e.g. at a
    singular configuration with ``null_compliance=None``, or it is not finite) the controller uses
    ``K_j(q_c)`` (bounded, and what ``gains="fixed"`` uses everywhere) and logs one warning on the
    ``multipoint_ctrl.drake.controller`` logger; ``fallback_count`` counts such evaluations. A
    torque that still is not finite (a NaN state or desired state) is replaced by zero, with one
    warning. No NaN or infinite torque ever leaves the system.

    Thread safety: one controller may be evaluated on several Contexts from several threads. The
    calls into ``mp`` (whose kinematics hold one Pinocchio Data) are serialised per ``mp``; nothing
    else is shared but :attr:`diagnostics`.
    """

    def __init__(
        self,
        mp: MultiPointCompliance,
        q_equilibrium: Any,
        damping: Any = None,
        gains: str = "every_step",
        gravity_compensation: bool = False,
        *,
        damping_ratio: float | None = None,
        desired_state_port: bool = False,
        plant: MultibodyPlant | None = None,
    ) -> None:
        super().__init__()
        if not isinstance(mp, MultiPointCompliance):
            raise InputError(f"mp: expected a MultiPointCompliance, got {type(mp).__name__}")
        robot = mp.robot
        if robot.nq != robot.nv:
            raise InputError(
                f"mp.robot: expected as many positions as velocities (revolute or prismatic "
                f"joints), got nq = {robot.nq}, nv = {robot.nv}"
            )
        m = robot.nv
        if not isinstance(gains, str) or gains not in GAINS:
            raise InputError(f"gains: expected one of {', '.join(map(repr, GAINS))}, got {gains!r}")
        if not isinstance(gravity_compensation, (bool, np.bool_)):
            raise InputError(f"gravity_compensation: expected True or False, got {gravity_compensation!r}")
        if not isinstance(desired_state_port, (bool, np.bool_)):
            raise InputError(f"desired_state_port: expected True or False, got {desired_state_port!r}")
        q_c = robot.check_q(q_equilibrium, "q_equilibrium").copy()
        q_c.setflags(write=False)
        if damping_ratio is not None and damping is not None:
            raise InputError("damping, damping_ratio: expected at most one of them, got both")
        zeta = None if damping_ratio is None else V.positive_scalar(damping_ratio, "damping_ratio")
        if plant is not None and not isinstance(plant, MultibodyPlant):
            raise InputError(f"plant: expected a pydrake MultibodyPlant, got {type(plant).__name__}")
        self._map = JointMap.trivial(m) if plant is None else JointMap.from_plant(plant, robot)

        sol = mp.solve(q_c)
        K_c = sol.K_joint
        if K_c is None or not np.isfinite(K_c).all():
            raise InputError(
                f"mp, q_equilibrium: expected a joint stiffness K_joint at q_equilibrium (it is the gains of "
                f"gains='fixed' and the fallback of 'every_step'), got none: "
                f"{sol.K_joint_reason or 'K_joint is not finite'}"
            )
        K_c = np.array(K_c)
        K_c.setflags(write=False)
        B: np.ndarray | float
        if zeta is not None:
            B_c = modal_damping(K_c, robot.mass_matrix(q_c), zeta)
            B = B_c
        else:
            B_c, b = _damping_matrix(DEFAULT_DAMPING if damping is None else damping, m)
            B = B_c if b is None else b  # a float: impedance_torque's b I
        B_c.setflags(write=False)

        self._mp = mp
        self._m = m
        self._q_c = q_c
        self._K_c = K_c
        self._B_c = B_c
        self._gains = gains
        self._zeta = zeta
        self._gravity = bool(gravity_compensation)
        self._B = B
        self._equilibrium_gains: _Gains = (K_c, B, None)
        self._kinematics_lock = _kinematics_lock(mp)
        self.diagnostics = ControllerDiagnostics()
        # the per-state part of the law, chosen once (None: the gains do not depend on the state)
        self._state_gains: Callable[[np.ndarray], _Gains] | None = None
        if gains == "every_step":
            self._state_gains = self._stiffness_gains if zeta is None else self._modal_gains
        elif self._gravity:
            self._state_gains = self._gravity_gains

        n_x, n_u = self._map.n_state, self._map.n_actuation
        self._state_port = self.DeclareVectorInputPort("estimated_state", n_x)
        self._desired_port = self.DeclareVectorInputPort("desired_state", n_x) if desired_state_port else None
        state_ticket = self.input_port_ticket(self._state_port.get_index())
        prereq = {state_ticket}
        self._gains_entry: CacheEntry | None = None
        self._inline_gains = self._state_gains
        if self._desired_port is not None:
            prereq.add(self.input_port_ticket(self._desired_port.get_index()))
            if self._state_gains is not None:
                calc_gains: Any = self._calc_gains  # Any: pydrake's stubs type a calc as (object, object)
                self._gains_entry = self.DeclareCacheEntry(
                    "state_gains",
                    ValueProducer(allocate=AbstractValue.Make(self._equilibrium_gains).Clone, calc=calc_gains),
                    {state_ticket},
                )
                prereq.add(self._gains_entry.ticket())
                self._inline_gains = None
        # Without a desired_state port the output's own cache entry (prerequisite: estimated_state)
        # keeps the per-state part: a second entry would add a Python callback per state and save nothing.
        self._actuation_port = self.DeclareVectorOutputPort("actuation", n_u, self._calc_actuation, prereq)

    # ------------------------------------------------------------------ ports
    def get_input_port_estimated_state(self) -> InputPort:
        """``[q; v]`` of the arm (or the plant's full state when built with ``plant``)."""
        return self._state_port

    def get_input_port_desired_state(self) -> InputPort:
        """``[q_d; v_d]``, the moving equilibrium; only with ``desired_state_port=True``.

        Raises:
            InputError: the controller was built without a ``desired_state`` port.
        """
        if self._desired_port is None:
            raise InputError(
                "desired_state_port: expected True for a desired_state input, got False "
                "(the controller was built without one)"
            )
        return self._desired_port

    def get_output_port_actuation(self) -> OutputPort:
        """Joint torques [N m], in the plant's actuator order."""
        return self._actuation_port

    # ------------------------------------------------------------------ properties
    @property
    def mp(self) -> MultiPointCompliance:
        """The arm and its compliance points."""
        return self._mp

    @property
    def q_equilibrium(self) -> np.ndarray:
        """The equilibrium ``q_c`` (m,) [rad] (read-only)."""
        return self._q_c

    @property
    def gains(self) -> str:
        """``"every_step"`` or ``"fixed"``."""
        return self._gains

    @property
    def K_equilibrium(self) -> np.ndarray:
        """``K_j(q_c)`` [N m/rad]: the gains of ``"fixed"``, the fallback of ``"every_step"``."""
        return self._K_c

    @property
    def damping_matrix(self) -> np.ndarray:
        """``B_j`` [N m s/rad] (at ``q_c`` where it is designed per state with ``damping_ratio``)."""
        return self._B_c

    @property
    def joint_map(self) -> JointMap:
        """Where Pinocchio's joints sit in the ports (the identity without ``plant``)."""
        return self._map

    @property
    def fallback_count(self) -> int:
        """Evaluations that fell back to the equilibrium gains (``diagnostics.fallback_count``)."""
        return self.diagnostics.fallback_count

    # ------------------------------------------------------------------ the per-state part
    def _calc_gains(self, context: Context, value: AbstractValue) -> None:
        """The cache entry's calc: the gains at the ``estimated_state``."""
        state_gains = self._state_gains
        assert state_gains is not None  # the entry is declared only then
        x: Any = self._state_port.Eval(context)  # Any: pydrake's stubs type the value as object
        jm = self._map
        value.set_value(state_gains(x[: self._m] if jm.identity else x[jm.q_index]))

    # Each of these returns a new (K_j, B_j, g) and records its fallbacks in the diagnostics. The
    # calls into mp hold its kinematics lock. K_j(q_c) stands in where stiffness(q) raises or gives
    # None; stiffness promises a finite K_j otherwise, which is checked here only where B_j(q) is
    # designed from it, and else by _calc_actuation where the torque is not finite.

    def _stiffness_gains(self, q: np.ndarray) -> _Gains:
        """``K_j(q)``, the constant ``B_j``, ``g(q)`` or None."""
        mp = self._mp
        with self._kinematics_lock:
            try:
                K, reason = mp.stiffness(q)  # solve(q)'s K_joint, without a ComplianceSolution
            except Exception as exc:  # the control loop must not crash; recorded below
                K, reason = None, f"{type(exc).__name__}: {exc}"
            g = mp.robot.gravity(q) if self._gravity else None
        if K is None:
            self.diagnostics.record_fallback(q, reason or "K_joint is None")
            K = self._K_c
        return K, self._B, g

    def _modal_gains(self, q: np.ndarray) -> _Gains:
        """``K_j(q)``, ``B_j(q) = modal_damping(K_j(q), M(q), zeta)``, ``g(q)`` or None."""
        mp = self._mp
        M = error = None
        with self._kinematics_lock:
            try:
                K, reason = mp.stiffness(q)
            except Exception as exc:
                K, reason = None, f"{type(exc).__name__}: {exc}"
            if K is not None:
                try:
                    M = mp.robot.mass_matrix(q)
                except Exception as exc:
                    error = f"modal damping: {type(exc).__name__}: {exc}"
            g = mp.robot.gravity(q) if self._gravity else None
        if K is None or not np.isfinite(K).all():
            self.diagnostics.record_fallback(q, reason or f"K_joint is {'None' if K is None else 'not finite'}")
            return self._K_c, self._B_c, g
        B = self._B_c
        if M is not None:
            try:
                B_q = modal_damping_unchecked(K, M, cast(float, self._zeta))  # not None: see __init__
                if np.isfinite(B_q).all():
                    B = B_q
            except Exception as exc:
                error = f"modal damping: {type(exc).__name__}: {exc}"
        if error is not None:
            self.diagnostics.record_fallback(q, error)
        return K, B, g

    def _gravity_gains(self, q: np.ndarray) -> _Gains:
        """The equilibrium's ``K_j`` and ``B_j``, ``g(q)``."""
        with self._kinematics_lock:
            g = self._mp.robot.gravity(q)
        return self._K_c, self._B, g

    # ------------------------------------------------------------------ output
    def _calc_actuation(self, context: Context, output: BasicVector) -> None:
        """The ``actuation`` output: eq. (19) in the actuator order."""
        x: Any = self._state_port.Eval(context)  # Any: pydrake's stubs type the value as object
        jm = self._map
        if jm.identity:
            m = self._m
            q, v = x[:m], x[m:]
        else:
            q, v = x[jm.q_index], x[jm.v_index]
        inline = self._inline_gains
        if inline is not None:
            K, B, g = inline(q)
        elif self._gains_entry is not None:
            gains: Any = self._gains_entry.Eval(context)
            K, B, g = gains
        else:
            K, B, g = self._equilibrium_gains
        if self._desired_port is None:
            q_d, v_d = self._q_c, None
        else:
            xd: Any = self._desired_port.Eval(context)
            q_d, v_d = (xd[:m], xd[m:]) if jm.identity else (xd[jm.q_index], xd[jm.v_index])
        tau = impedance_torque(K, B, q, v, q_d, g, v_d)
        if not math.isfinite(sum(tau.tolist())):  # a Python sum: cheaper than tau.sum() for m ~ 10
            tau = self._finite_torque(K, B, g, q, v, q_d, v_d)
        u: Any = tau if jm.identity else tau[jm.u_index]  # Any: pydrake's stubs match no numpy array
        output.SetFromVector(u)

    def _finite_torque(
        self,
        K: np.ndarray,
        B: np.ndarray | float,
        g: np.ndarray | None,
        q: np.ndarray,
        v: np.ndarray,
        q_d: np.ndarray,
        v_d: np.ndarray | None,
    ) -> np.ndarray:
        """The torque where eq. (19) gave a non-finite one.

        With ``K_j(q_c)`` where ``K_j`` itself is not finite (a fallback); zero where the torque is
        still not finite (a non-finite state or desired state). Both are recorded in
        :attr:`diagnostics`.
        """
        K_c = self._K_c
        if K is not K_c and not np.isfinite(K).all():
            self.diagnostics.record_fallback(q, "K_joint is not finite")
            tau = impedance_torque(K_c, B, q, v, q_d, g, v_d)
            if math.isfinite(sum(tau.tolist())):
                return tau
        self.diagnostics.record_nonfinite()
        return np.zeros(self._m)

    def __repr__(self) -> str:
        B = self._equilibrium_gains[1]
        damping = (
            f"damping_ratio={self._zeta}"
            if self._zeta is not None
            else (f"damping={B}" if isinstance(B, float) else "damping=matrix")
        )
        return (
            f"MultiPointComplianceController(points={self._mp.point_names}, gains={self._gains!r}, {damping}, "
            f"gravity_compensation={self._gravity}, desired_state_port={self._desired_port is not None})"
        )


def _damping_matrix(damping: Any, m: int) -> tuple[np.ndarray, float | None]:
    """``(B, b)``: the damping matrix, and the scalar when it is ``b I``."""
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
