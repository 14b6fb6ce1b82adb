"""The records of a sweep's scenarios: :class:`Scenario`, :class:`PointSpec`, :class:`ObstacleSpec` (JSON).

They hold no random numbers and no models: :mod:`multipoint_ctrl.apps.sweep.space` draws
them and builds the controllers and the obstacle scene from them.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ...core.points import CompliancePoint
from ...errors import InputError
from ...kinematics.obstacles import Box, Sphere

__all__ = ["Matrix3", "as_tuple", "as_matrix3", "PointSpec", "ObstacleSpec", "Scenario", "DEFAULT_DURATION"]

#: simulated time of a run [s]
DEFAULT_DURATION = 3.0
Matrix3 = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]


def as_tuple(a: Any) -> tuple[float, ...]:
    """``a`` flattened into a tuple of floats."""
    return tuple(float(x) for x in np.asarray(a, dtype=float).ravel())


def as_matrix3(R: Any) -> Matrix3:
    """A 3 x 3 matrix as a tuple of its rows."""
    R = np.asarray(R, dtype=float)
    return (as_tuple(R[0]), as_tuple(R[1]), as_tuple(R[2]))  # type: ignore[return-value]


@dataclass(frozen=True)
class PointSpec:
    """One compliance point of a scenario, as plain numbers.

    Attributes:
        name: "end" (the end-point), "v1", "v2" (virtual end-points).
        frame: the link frame it is fixed on.
        offset: its position in that frame [m].
        axes: "planar", "spatial", "translation", or row indices into (vx, vy, vz, wx, wy, wz).
        compliance: the diagonal of ``C*_i`` in the task frame [m/N, rad/(N m)].
        weight: its weight in eq. (11).
        R_WT: its task frame's rotation (rows of the 3 x 3 matrix), or None for world axes.
    """

    name: str
    frame: str
    offset: tuple[float, ...]
    axes: str | tuple[int, ...]
    compliance: tuple[float, ...]
    weight: float = 1.0
    R_WT: Matrix3 | None = None

    def point(self) -> CompliancePoint:
        """The :class:`~multipoint_ctrl.CompliancePoint` it describes."""
        return CompliancePoint(
            self.name,
            self.frame,
            offset=np.array(self.offset),
            axes=self.axes if isinstance(self.axes, str) else list(self.axes),
            compliance=np.array(self.compliance),
            weight=self.weight,
            task_frame="world" if self.R_WT is None else np.array(self.R_WT),
        )


@dataclass(frozen=True)
class ObstacleSpec:
    """An obstacle: ``kind`` "box" (``size``: three side lengths) or "sphere" (``size``: the radius) [m]."""

    name: str
    kind: str
    size: tuple[float, ...]
    R_WO: Matrix3
    p_WO: tuple[float, ...]

    def obstacle(self) -> Box | Sphere:
        """The :class:`~multipoint_ctrl.kinematics.obstacles.Box` or ``Sphere``."""
        pose = (np.array(self.R_WO), np.array(self.p_WO))
        if self.kind == "box":
            return Box(self.name, size=np.array(self.size), X_WO=pose)
        if self.kind == "sphere":
            return Sphere(self.name, radius=self.size[0], X_WO=pose)
        raise InputError(f"kind: expected 'box' or 'sphere', got {self.kind!r}")


@dataclass(frozen=True)
class Scenario:
    """One closed-loop comparison: multi-point control and its active-stiffness baseline.

    Attributes:
        id: unique within a sweep: ``"<space>-s<seed>-<index>"``.
        space, seed, index: where it was drawn from.
        arm: a name of :data:`multipoint_ctrl.kinematics.robots.ARMS`.
        q_c: the equilibrium [rad].
        cond_J: the condition number of the stacked Jacobian at ``q_c`` (inf where singular).
        points: the end-point first, then the virtual points.
        null_compliance: both controllers' self-motion compliance [rad/(N m)].
        gap: the first virtual point to the near face of each obstacle at ``q_c`` [m].
        obstacles: the obstacles.
        disturbance_point: the point the force acts at.
        force_direction: its unit direction, world axes.
        force_magnitude: its magnitude [N].
        profile: "pulse" (``T_ON`` for ``PULSE_DURATION``) or "step" (held from ``T_ON``).
        damping: ``B_j = b I`` [N m s/rad], the same for both controllers.
        gains: the controller's gains mode ("desired", "measured", "fixed").
        period: the sampled controller's period [s], or None (continuous).
        gravity_compensation: the controller adds ``g(q)``.
        duration: simulated time [s].
        integrator: the integrator scheme of both closed loops (``simulate``'s ``integrator``).
    """

    id: str
    space: str
    seed: int
    index: int
    arm: str
    q_c: tuple[float, ...]
    cond_J: float
    points: tuple[PointSpec, ...]
    null_compliance: float
    gap: float
    obstacles: tuple[ObstacleSpec, ...]
    disturbance_point: str
    force_direction: tuple[float, ...]
    force_magnitude: float
    profile: str
    damping: float
    gains: str
    period: float | None
    gravity_compensation: bool
    duration: float = DEFAULT_DURATION
    integrator: str = "runge_kutta3"

    def to_json(self) -> str:
        """The scenario as one JSON object (:meth:`from_json` reads it back)."""
        return json.dumps(asdict(self), allow_nan=True)

    @classmethod
    def from_json(cls, text: str) -> Scenario:
        """The scenario written by :meth:`to_json`."""
        d = json.loads(text)
        d["q_c"], d["force_direction"] = tuple(d["q_c"]), tuple(d["force_direction"])
        pts = []
        for p in d["points"]:
            axes = p["axes"] if isinstance(p["axes"], str) else tuple(p["axes"])
            R = None if p["R_WT"] is None else tuple(tuple(r) for r in p["R_WT"])
            pts.append(
                PointSpec(
                    **{**p, "offset": tuple(p["offset"]), "compliance": tuple(p["compliance"]), "axes": axes, "R_WT": R}
                )
            )
        obs = [
            ObstacleSpec(
                **{**o, "size": tuple(o["size"]), "p_WO": tuple(o["p_WO"]), "R_WO": tuple(tuple(r) for r in o["R_WO"])}
            )
            for o in d["obstacles"]
        ]
        return cls(**{**d, "points": tuple(pts), "obstacles": tuple(obs)})

    @property
    def force(self) -> np.ndarray:
        """The disturbance force, world axes [N]."""
        return self.force_magnitude * np.array(self.force_direction)
