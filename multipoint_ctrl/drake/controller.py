"""MultiPointComplianceController: the multi-point compliance law (eq. 19) as a Drake LeafSystem.

Thin by design: it turns the ``estimated_state`` (and optional ``desired_state``) port into arrays,
asks the framework-free :class:`~multipoint_ctrl.MultiPointCompliance` for ``K_j(q)`` (and
Pinocchio for ``M(q)``, ``g(q)``), and does the matrix-vector products of
``tau = -K_j (q - q_c) - B_j (v - v_c) (+ g(q))``. The per-state part is cached with
``estimated_state`` as its only prerequisite, as Drake's own controllers keep their per-state
kinematics: in a cache entry of its own where a ``desired_state`` port exists (a new desired state
does not solve again), else in the ``actuation`` output's cache entry, which then depends on
``estimated_state`` alone.
"""

from __future__ import annotations

import logging
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import LeafSystem, ValueProducer

from ..core import validate as V
from ..errors import InputError
from ..core.law import modal_damping, modal_damping_unchecked
from ..kinematics.multipoint import MultiPointCompliance
from .plant import JointMap

__all__ = ["MultiPointComplianceController", "DEFAULT_DAMPING", "GAINS"]

_log = logging.getLogger(__name__)

#: Default joint damping ``B_j = 1.0 I`` [N m s/rad]. A constant ``B_j``, the same whatever the
#: stiffness, so that two controllers that differ in ``K_j`` only (multi-point control and its
#: active stiffness baseline) are compared with the same damping, as the paper does. On the paper's
#: six-link arm at ``q_c`` it gives modal damping ratios of 0.66-7.5 with the multi-point ``K_j``
#: and 0.55-1.8 with the active-stiffness ``K_j`` (null compliance 0.1): every mode at least
#: moderately damped. ``damping_ratio`` designs ``B_j`` from ``K_j`` and ``M(q)`` instead.
DEFAULT_DAMPING = 1.0

#: The accepted values of ``gains``.
GAINS = ("every_step", "fixed")


class _StateGains:
    """The per-state part of the law (the cache entry's value): K_j(q), B_j(q), g(q)."""

    __slots__ = ("K", "B", "g", "fallback")

    def __init__(self):
        self.K = None
        self.B = None
        self.g = None
        self.fallback = False


class MultiPointComplianceController(LeafSystem):
    """Joint torque of multi-point compliance control, eq. (19) written as a restoring law.

    ``tau = -K_j(q) (q - q_c) - B_j (v - v_c) + [g(q)]`` [N m], where ``K_j = C_j^{-1}`` is the joint
    stiffness that :meth:`MultiPointCompliance.solve` gives (eq. 14-16), ``q_c`` the equilibrium
    (``v_c = 0``), or the ``desired_state`` input when that port is declared.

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
    """

    def __init__(
        self,
        mp: MultiPointCompliance,
        q_equilibrium,
        damping=None,
        gains: str = "every_step",
        gravity_compensation: bool = False,
        *,
        damping_ratio=None,
        desired_state_port: bool = False,
        plant: MultibodyPlant | None = None,
    ):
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
        self._map = JointMap.trivial(m) if plant is None else self._plant_map(plant, mp)

        self._mp = mp
        self._m = m
        self._q_c = q_c
        self._gains = gains
        self._zeta = zeta
        self._gravity = bool(gravity_compensation)
        self._every_step = gains == "every_step"
        self.fallback_count = 0
        self._warned_fallback = False
        self._warned_nonfinite = False

        sol = mp.solve(q_c)
        K_c = sol.K_joint
        if K_c is None or not np.isfinite(K_c).all():
            raise InputError(
                f"mp, q_equilibrium: expected a joint stiffness K_joint at q_equilibrium (it is the gains of "
                f"gains='fixed' and the fallback of 'every_step'), got none: "
                f"{sol.K_joint_reason or 'K_joint is not finite'}"
            )
        self._K_c = np.array(K_c)
        self._K_c.setflags(write=False)
        if zeta is not None:
            self._B_c = modal_damping(self._K_c, robot.mass_matrix(q_c), zeta)
            self._b = None
        else:
            self._B_c, self._b = self._damping_matrix(DEFAULT_DAMPING if damping is None else damping, m)
        self._B_c.setflags(write=False)
        self._per_state_K = self._every_step
        self._per_state_B = self._every_step and zeta is not None

        # ports
        n_x, n_u = self._map.n_state, self._map.n_actuation
        self._state_port = self.DeclareVectorInputPort("estimated_state", n_x)
        self._desired_port = self.DeclareVectorInputPort("desired_state", n_x) if desired_state_port else None
        prereq = {self.input_port_ticket(self._state_port.get_index())}
        if self._desired_port is not None:
            prereq.add(self.input_port_ticket(self._desired_port.get_index()))
        # The per-state part (K_j(q), B_j(q), g(q)) depends on estimated_state only. With a
        # desired_state port it sits in its own cache entry, so that a new desired state does not
        # solve again. Without one the torque is a function of estimated_state alone and the
        # actuation output's own cache entry, whose only prerequisite is estimated_state, keeps it:
        # a second cache entry would add a Python callback per state and save nothing.
        self._per_state = self._per_state_K or self._per_state_B or self._gravity
        self._cache = None
        if self._per_state and self._desired_port is not None:
            self._cache = self.DeclareCacheEntry(
                "state_gains",
                ValueProducer(allocate=AbstractValue.Make(_StateGains()).Clone, calc=self._calc_state_gains),
                {self.input_port_ticket(self._state_port.get_index())},
            )
            prereq.add(self._cache.ticket())
        self._scratch = _StateGains()
        # the usual set-up (K_j(q) per state, constant B_j, no desired_state) has an output of its own
        lean = self._per_state_K and not self._per_state_B and self._desired_port is None
        calc = self._calc_actuation_every_step if lean else self._calc_actuation
        self._actuation_port = self.DeclareVectorOutputPort("actuation", n_u, calc, prereq)

    # ------------------------------------------------------------------ construction helpers
    @staticmethod
    def _plant_map(plant, mp) -> JointMap:
        if not isinstance(plant, MultibodyPlant):
            raise InputError(f"plant: expected a pydrake MultibodyPlant, got {type(plant).__name__}")
        return JointMap.from_plant(plant, mp.robot)

    @staticmethod
    def _damping_matrix(damping, m: int) -> tuple[np.ndarray, float | None]:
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

    # ------------------------------------------------------------------ ports
    def get_input_port_estimated_state(self):
        """``[q; v]`` of the arm (or the plant's full state when built with ``plant``)."""
        return self._state_port

    def get_input_port_desired_state(self):
        """``[q_d; v_d]``, the moving equilibrium; only with ``desired_state_port=True``."""
        if self._desired_port is None:
            raise InputError(
                "desired_state_port: expected True for a desired_state input, got False "
                "(the controller was built without one)"
            )
        return self._desired_port

    def get_output_port_actuation(self):
        """Joint torques [N m], in the plant's actuator order."""
        return self._actuation_port

    # ------------------------------------------------------------------ properties
    @property
    def mp(self) -> MultiPointCompliance:
        return self._mp

    @property
    def q_equilibrium(self) -> np.ndarray:
        return self._q_c

    @property
    def gains(self) -> str:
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
        return self._map

    # ------------------------------------------------------------------ per-state (cache entry)
    def _calc_state_gains(self, context, value) -> None:
        x = self._state_port.Eval(context)
        self._state_gains(x[: self._m] if self._map.identity else x[self._map.q_index], value.get_mutable_value())

    def _state_gains(self, q: np.ndarray, s: _StateGains) -> None:
        """Fill ``s`` with ``K_j(q)``, ``B_j(q)``, ``g(q)`` (those that depend on the state)."""
        s.fallback = False
        if self._per_state_K:
            K, reason = None, None
            try:
                K, reason = self._mp.stiffness(q)  # solve(q)'s K_joint, without a ComplianceSolution
                if K is None:
                    reason = reason or "K_joint is None"
                elif not math.isfinite(K.sum()) and not np.isfinite(K).all():  # one sum: the usual case
                    K, reason = None, "K_joint is not finite"
            except Exception as exc:  # the control loop must not crash; logged once below
                reason = f"{type(exc).__name__}: {exc}"
            if K is None:
                K = self._K_c
                s.fallback = True
                self._on_fallback(q, reason)
            s.K = K
        if self._per_state_B:
            B = None
            if not s.fallback:
                try:
                    B = modal_damping_unchecked(s.K, self._mp.robot.mass_matrix(q), self._zeta)
                    if not np.isfinite(B).all():
                        B = None
                except Exception as exc:
                    self._on_fallback(q, f"modal damping: {type(exc).__name__}: {exc}")
            s.B = self._B_c if B is None else B
        if self._gravity:
            s.g = self._mp.robot.gravity(q)

    def _on_fallback(self, q, reason) -> None:
        self.fallback_count += 1
        if not self._warned_fallback:
            self._warned_fallback = True
            _log.warning(
                "MultiPointComplianceController: no usable K_joint at q = %s (%s); using K_joint at "
                "q_equilibrium instead (warned once; see fallback_count)",
                np.array2string(np.asarray(q), precision=4),
                reason,
            )

    # ------------------------------------------------------------------ output
    def _torque(self, K, B, q, q_d, dv, g) -> np.ndarray:
        """``-K (q - q_d) - B dv (+ g)`` in the actuator order; zero (warned once) where not finite."""
        tau = K @ (q_d - q)  # = -(K @ (q - q_d)), exactly
        if self._b is not None and not self._per_state_B:
            tau -= self._b * dv
        else:
            tau -= B @ dv
        if g is not None:
            tau += g
        if not math.isfinite(tau.sum()):
            tau = np.zeros(self._m)
            if not self._warned_nonfinite:
                self._warned_nonfinite = True
                _log.warning(
                    "MultiPointComplianceController: non-finite torque (state or desired state not "
                    "finite?); sending zero torque instead (warned once)"
                )
        return tau if self._map.identity else tau[self._map.u_index]

    def _calc_actuation(self, context, output) -> None:
        x = self._state_port.Eval(context)
        m, jm = self._m, self._map
        if jm.identity:
            q, v = x[:m], x[m:]
        else:
            q, v = x[jm.q_index], x[jm.v_index]
        if self._per_state and self._cache is None:  # no desired_state: see the constructor
            s = self._scratch
            self._state_gains(q, s)
            output.SetFromVector(
                self._torque(
                    s.K if self._per_state_K else self._K_c,
                    s.B if self._per_state_B else self._B_c,
                    q,
                    self._q_c,
                    v,
                    s.g if self._gravity else None,
                )
            )
            return
        if self._desired_port is None:
            q_d, dv = self._q_c, v
        else:
            xd = self._desired_port.Eval(context)
            if jm.identity:
                q_d, dv = xd[:m], v - xd[m:]
            else:
                q_d, dv = xd[jm.q_index], v - xd[jm.v_index]
        K, B, g = self._K_c, self._B_c, None
        if self._cache is not None:
            s = self._cache.Eval(context)
            if self._per_state_K:
                K = s.K
            if self._per_state_B:
                B = s.B
            g = s.g
        output.SetFromVector(self._torque(K, B, q, q_d, dv, g))

    def _calc_actuation_every_step(self, context, output) -> None:
        """The output of ``gains="every_step"`` with a constant ``B_j`` and no ``desired_state``:
        :meth:`_calc_actuation` with the per-state part inlined. ``K_j(q)`` from
        ``MultiPointCompliance.stiffness``, which is finite or None; whether ``K_j`` is finite is
        asked again only where the torque is not (a replaced ``stiffness`` that breaks that promise
        still falls back to ``K_j(q_c)`` there, and no torque that is not finite leaves).
        """
        x = self._state_port.Eval(context)
        jm = self._map
        if jm.identity:
            m = self._m
            q, v = x[:m], x[m:]
        else:
            q, v = x[jm.q_index], x[jm.v_index]
        try:
            K, reason = self._mp.stiffness(q)
        except Exception as exc:  # the control loop must not crash; logged once
            K, reason = None, f"{type(exc).__name__}: {exc}"
        fallback = K is None
        if fallback:
            K = self._K_c
            self._on_fallback(q, reason or "K_joint is None")
        tau = K @ (self._q_c - q)  # = -(K @ (q - q_c)), exactly
        if self._b is not None:
            tau -= self._b * v
        else:
            tau -= self._B_c @ v
        g = self._mp.robot.gravity(q) if self._gravity else None
        if g is not None:
            tau += g
        if not math.isfinite(sum(tau.tolist())):  # a Python sum: cheaper than tau.sum() for m ~ 10
            if not fallback and not np.isfinite(K).all():
                self._on_fallback(q, "K_joint is not finite")
            tau = self._torque(self._K_c, self._B_c, q, self._q_c, v, g)  # zero where still not finite
            output.SetFromVector(tau)
            return
        output.SetFromVector(tau if jm.identity else tau[jm.u_index])

    def __repr__(self) -> str:
        damping = (
            f"damping_ratio={self._zeta}"
            if self._zeta is not None
            else (f"damping={self._b}" if self._b is not None else "damping=matrix")
        )
        return (
            f"MultiPointComplianceController(points={self._mp.point_names}, gains={self._gains!r}, {damping}, "
            f"gravity_compensation={self._gravity}, desired_state_port={self._desired_port is not None})"
        )
