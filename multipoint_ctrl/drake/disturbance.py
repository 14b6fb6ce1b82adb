"""Disturbances: a force (and torque) on a point of the arm, given in a task frame, with a time profile.

:class:`Disturbance` is the plain specification (frame, offset, force, torque, ``R_WT``, profile);
:class:`DisturbanceSource` is the LeafSystem that turns it into the ``ExternallyAppliedSpatialForce``
list a MultibodyPlant takes on ``get_applied_spatial_force_input_port()``. Profiles: :class:`Step`
(on/off times), :class:`Pulse` (start, duration) or any callable ``t -> scale``.
:class:`ExternalTorque` is the joint torque those forces apply, as Drake computes it (what a
momentum observer estimates).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from pydrake.common.value import AbstractValue, Value
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex, MultibodyForces
from pydrake.systems.framework import BasicVector, Context, LeafSystem, OutputPort

from ..core import validate as V
from ..core.points import check_rotation
from ..errors import InputError
from ..kinematics.multipoint import MultiPointCompliance
from .plant import JointMap, drake_frame

__all__ = ["Step", "Pulse", "Disturbance", "DisturbanceSource", "ExternalTorque"]


def _time(value: Any, name: str, *, allow_inf: bool = False) -> float:
    try:
        t = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a time [s], got {value!r}") from None
    if math.isnan(t) or (math.isinf(t) and not allow_inf) or t < 0.0:
        raise InputError(f"{name}: expected a non-negative {'' if allow_inf else 'finite '}time [s], got {t!r}")
    return t


@dataclass(frozen=True)
class Step:
    """On (scale 1) for ``t_on <= t < t_off`` [s], off (0) otherwise.

    Args:
        t_on: the time it turns on [s].
        t_off: the time it turns off [s]; None or ``inf``: held (stored as ``inf``).
    """

    t_on: float = 0.0
    t_off: float | None = math.inf

    def __post_init__(self) -> None:
        object.__setattr__(self, "t_on", _time(self.t_on, "t_on"))
        t_off = _time(math.inf if self.t_off is None else self.t_off, "t_off", allow_inf=True)
        object.__setattr__(self, "t_off", t_off)
        if t_off <= self.t_on:
            raise InputError(f"t_off: expected a time after t_on = {self.t_on} s, got {t_off}")

    @property
    def _t_off(self) -> float:
        return math.inf if self.t_off is None else self.t_off  # never None after __post_init__

    def __call__(self, t: float) -> float:
        """The scale at ``t`` [s]: 1 or 0."""
        return 1.0 if self.t_on <= t < self._t_off else 0.0

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """The times where the profile jumps (the simulator ends a step there)."""
        t_off = self._t_off
        return (self.t_on,) if math.isinf(t_off) else (self.t_on, t_off)


@dataclass(frozen=True)
class Pulse:
    """A rectangular pulse: on (scale 1) for ``t_on <= t < t_on + duration``, off (0) otherwise.

    Args:
        t_on: the time it turns on [s].
        duration: how long it stays on [s], positive.
    """

    t_on: float
    duration: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "t_on", _time(self.t_on, "t_on"))
        d = _time(self.duration, "duration")
        if d <= 0.0:
            raise InputError(f"duration: expected a positive time [s], got {d!r}")
        object.__setattr__(self, "duration", d)

    @property
    def t_off(self) -> float:
        """The time it turns off [s]."""
        return self.t_on + self.duration

    def __call__(self, t: float) -> float:
        """The scale at ``t`` [s]: 1 or 0."""
        return 1.0 if self.t_on <= t < self.t_off else 0.0

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """The times where the profile jumps (the simulator ends a step there)."""
        return (self.t_on, self.t_off)


def _vec3(value: ArrayLike, name: str) -> np.ndarray:
    a = np.array(V.vector(value, name, 3), dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Disturbance:
    """A force (and torque) on a point fixed to a robot frame, in a task frame, with a profile.

    Args:
        frame: the robot frame the point is on (a URDF link such as ``"tip"`` or ``"link3"``, or a
            Pinocchio joint frame, which is its child link's frame).
        offset: the point in that frame ``p_FQ`` [m]; default its origin.
        force: the force ``f_T`` in the task frame [N]; default zero.
        torque: the torque ``tau_T`` in the task frame [N m]; default (or None) zero.
        R_WT: the task frame's rotation in world (columns: task axes in world); default (or None)
            world.
        profile: :class:`Step`, :class:`Pulse` or a callable ``t -> scale`` (a finite number, which
            multiplies force and torque, checked at every evaluation); default a step held from ``t = 0``.

    The applied wrench is ``s(t) R_WT [tau_T; f_T]`` at the point, in world coordinates.
    """

    frame: str
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    torque: np.ndarray = field(default_factory=lambda: np.zeros(3))
    R_WT: np.ndarray = field(default_factory=lambda: np.eye(3))
    profile: Step | Pulse | Callable[[float], float] = field(default_factory=Step)

    def __post_init__(self) -> None:
        if not isinstance(self.frame, str) or not self.frame:
            raise InputError(f"frame: expected a frame name (non-empty string), got {self.frame!r}")
        set_ = object.__setattr__
        set_(self, "offset", _vec3(self.offset, "offset"))
        set_(self, "force", _vec3(self.force, "force"))
        set_(self, "torque", _vec3(np.zeros(3) if self.torque is None else self.torque, "torque"))
        R = np.eye(3) if self.R_WT is None else check_rotation(self.R_WT, "R_WT")
        R = np.array(R, dtype=float)
        R.setflags(write=False)
        set_(self, "R_WT", R)
        p = self.profile
        if not isinstance(p, (Step, Pulse)):
            if not callable(p):
                raise InputError(f"profile: expected Step, Pulse or a callable t -> scale, got {type(p).__name__}")
            self.scale(0.0)

    @classmethod
    def at_point(
        cls,
        mp: MultiPointCompliance,
        point_name: str,
        force: ArrayLike,
        torque: ArrayLike | None = None,
        profile: Step | Pulse | Callable[[float], float] | None = None,
        *,
        q: ArrayLike | None = None,
    ) -> Disturbance:
        """A disturbance at a compliance point of ``mp``, in the point's task frame.

        The task frame is the point's: world, its fixed ``R_WT``, or, for "local" and callable task
        frames, its rotation at ``q`` (required then), e.g. the equilibrium.

        Args:
            mp: the compliance points.
            point_name: the point the disturbance acts at (its frame and offset).
            force: the force in the point's task frame (3,) [N].
            torque: the torque in the point's task frame (3,) [N m]; default zero.
            profile: the time profile; default a step held from ``t = 0``.
            q: the configuration that fixes a "local" or callable task frame [rad].

        Returns:
            The disturbance.

        Raises:
            InputError: the task frame moves and ``q`` is None.
        """
        p = mp.point(point_name)
        tf = p.task_frame
        R: np.ndarray
        if isinstance(tf, np.ndarray):
            R = tf
        elif isinstance(tf, str) and tf == "world":
            R = np.eye(3)
        else:
            if q is None:
                raise InputError(
                    f"q: expected the configuration that fixes point {point_name!r}'s task frame "
                    f"({tf if isinstance(tf, str) else 'callable'}), got None"
                )
            R = mp.task_rotations(q)[point_name]
        return cls(
            p.frame,
            np.asarray(p.offset, dtype=float),
            np.asarray(force, dtype=float),
            np.zeros(3) if torque is None else np.asarray(torque, dtype=float),
            R,
            Step() if profile is None else profile,
        )

    def scale(self, t: float) -> float:
        """The profile at ``t`` [s], checked at every call (a callable may turn bad at any time).

        Raises:
            InputError: the profile raised, or gave no finite number, at ``t``.
        """
        p = self.profile
        if isinstance(p, (Step, Pulse)):
            return p(t)
        try:
            s = p(t)
        except Exception as exc:
            raise InputError(
                f"profile: expected a callable t -> scale (a finite number), calling it at t = {t!r} s "
                f"raised {type(exc).__name__}: {exc}"
            ) from exc
        x = V.real_scalar(s, f"profile(t = {t!r} s)", "a finite scale (a number)")
        if not math.isfinite(x):
            raise InputError(f"profile: expected a finite scale, got {x!r} at t = {t!r} s")
        return x

    def wrench_W(self, t: float) -> np.ndarray:
        """``[torque_W; force_W]`` (6,) at ``t`` [N m, N] (Drake's SpatialForce order)."""
        s = self.scale(t)
        return np.concatenate((self.R_WT @ self.torque, self.R_WT @ self.force)) * s

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """The profile's jumps (none for a callable profile) [s]."""
        return tuple(getattr(self.profile, "breakpoints", ()))


class DisturbanceSource(LeafSystem):
    """A LeafSystem applying a :class:`Disturbance` to a MultibodyPlant.

    Output ports: ``spatial_forces`` (a list of one ``ExternallyAppliedSpatialForce``, for
    ``plant.get_applied_spatial_force_input_port()``) and ``wrench`` (6,): ``[torque_W; force_W]``
    applied [N m, N], for logging. A Step or Pulse profile's jumps are declared as (empty) publish
    events, so that a variable-step integrator ends a step on each jump and cannot step over a
    short pulse.

    Args:
        plant: the finalized plant the disturbance acts on.
        disturbance: what to apply.
        instance: the model instance whose frame ``disturbance.frame`` names; default any.
    """

    def __init__(
        self, plant: MultibodyPlant, disturbance: Disturbance, instance: ModelInstanceIndex | None = None
    ) -> None:
        super().__init__()
        if not isinstance(disturbance, Disturbance):
            raise InputError(f"disturbance: expected a Disturbance, got {type(disturbance).__name__}")
        self.disturbance = disturbance
        F = drake_frame(plant, disturbance.frame, instance, argument="disturbance.frame")
        body = F.body()
        self._body_index = body.index()
        X_BF = F.GetFixedPoseInBodyFrame()
        p_BoBq_B = np.asarray(X_BF.multiply(disturbance.offset), dtype=float).reshape(3)
        self.p_BoBq_B: Any = p_BoBq_B  # Any: pydrake's stubs match no numpy array
        self.body_name = body.name()
        self._tau = disturbance.R_WT @ disturbance.torque
        self._f = disturbance.R_WT @ disturbance.force
        calc_forces: Any = self._calc_spatial_forces  # Any: pydrake's stubs type a calc as (object, object)
        self.DeclareAbstractOutputPort(
            "spatial_forces",
            lambda: Value[list[ExternallyAppliedSpatialForce]](),
            calc_forces,
            {self.time_ticket()},
        )
        self.DeclareVectorOutputPort("wrench", 6, self._calc_wrench, {self.time_ticket()})
        for t in disturbance.breakpoints:
            if t > 0.0:
                self.DeclarePeriodicPublishEvent(period_sec=1e9, offset_sec=t, publish=self._noop)

    def _noop(self, context: Context) -> None:
        return None

    def get_output_port_spatial_forces(self) -> OutputPort:
        """The ``ExternallyAppliedSpatialForce`` list, for the plant's applied spatial force input."""
        return self.get_output_port(0)

    def get_output_port_wrench(self) -> OutputPort:
        """``[torque_W; force_W]`` (6,) applied [N m, N], for logging."""
        return self.get_output_port(1)

    def _calc_spatial_forces(self, context: Context, output: AbstractValue) -> None:
        s = self.disturbance.scale(context.get_time())
        f = ExternallyAppliedSpatialForce()
        f.body_index = self._body_index
        f.p_BoBq_B = self.p_BoBq_B
        f.F_Bq_W = SpatialForce(s * self._tau, s * self._f)
        output.set_value([f])

    def _calc_wrench(self, context: Context, output: BasicVector) -> None:
        s = self.disturbance.scale(context.get_time())
        wrench: Any = np.concatenate((s * self._tau, s * self._f))  # Any: pydrake's stubs match no numpy array
        output.SetFromVector(wrench)


class ExternalTorque(LeafSystem):
    """The generalized force that applied spatial forces exert on the arm [N m], in the actuation order.

    Drake's own computation (``RigidBody.AddInForce`` and ``MultibodyPlant.CalcGeneralizedForces``
    at the plant's state): what an ideal external-torque estimate of the arm would read. A momentum
    observer's estimate is this through ``r' = K_O (tau_ext - r)``; the simulation adds that low-pass.

    Args:
        plant: the finalized plant the forces act on.
        joint_map: where the arm's joints sit in the plant's state and actuation.

    Input ports: ``state`` (the plant's state) and ``spatial_forces`` (a list of
    ``ExternallyAppliedSpatialForce``). Output port: ``external_torque`` (the actuation's size and order).
    """

    def __init__(self, plant: MultibodyPlant, joint_map: JointMap) -> None:
        super().__init__()
        self._plant = plant
        self._plant_context = plant.CreateDefaultContext()
        self._map = joint_map
        self._state = self.DeclareVectorInputPort("state", plant.num_multibody_states())
        self._forces = self.DeclareAbstractInputPort("spatial_forces", Value[list[ExternallyAppliedSpatialForce]]())
        self.DeclareVectorOutputPort("external_torque", joint_map.n_actuation, self._calc)

    def get_input_port_state(self) -> Any:
        """The plant's state."""
        return self._state

    def get_input_port_spatial_forces(self) -> Any:
        """The applied spatial forces."""
        return self._forces

    def _calc(self, context: Context, output: BasicVector) -> None:
        plant, ctx = self._plant, self._plant_context
        x: Any = self._state.Eval(context)
        plant.SetPositionsAndVelocities(ctx, x)
        forces = MultibodyForces(plant)
        applied: Any = self._forces.Eval(context)
        world = plant.world_frame()
        for f in applied:
            plant.get_body(f.body_index).AddInForce(ctx, f.p_BoBq_B, f.F_Bq_W, world, forces)
        gf = np.asarray(plant.CalcGeneralizedForces(ctx, forces))
        tau = gf[self._map.v_index - plant.num_positions()]  # (v_index: offsets into the full state)
        u: Any = tau[self._map.u_index]
        output.SetFromVector(u)
