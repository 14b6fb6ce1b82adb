"""Obstacle-driven virtual end-points: compliance points placed at every solve where a link nears an obstacle.

The paper defines a virtual end-point as the point of the arm closest to an obstacle, then fixes it
at the middle of link 3. :class:`ObstaclePoints` is a *point source* that does what the definition
says: in the ``points`` list of :class:`~multipoint_ctrl.MultiPointCompliance`, beside ordinary
:class:`~multipoint_ctrl.CompliancePoint` s, it asks an
:class:`~multipoint_ctrl.kinematics.obstacles.ObstacleScene` (Coal's signed distances through Pinocchio) at
every ``solve(q)`` for the (link, obstacle) pairs closer than ``activation_distance`` and puts one
virtual point at each pair's closest point P on the link.

**The point's rows.** Its Jacobian is the link's: ``Jv_P = Jv_L - [p_WP - p_WL]x Jw_L``
(``LOCAL_WORLD_ALIGNED``, L the link frame), expressed in the task frame ``R_WT`` of
:func:`~multipoint_ctrl.kinematics.obstacles.normal_task_frame`, whose **y axis is the separating normal**
(from the link towards the obstacle). ``axes`` chooses the rows:

* ``"normal"`` (default): the normal row only, ``n^T Jv_P``. This is the one direction that changes
  the clearance; one row per point keeps the problem as little constrained as possible (the
  paper's end-point and one obstacle point on the six-link arm: 4 rows for 6 joints, where ``C*`` is
  achieved exactly), two obstacles facing each other across a link add two rows, not six, and the
  rows do not depend on the tangent axes, which are arbitrary on a flat face;
* ``"translation"``: tangent x, normal y, tangent z (``tangent_compliance`` along the tangents);
* ``"planar"``: tangent x, normal y and the rotation about z (``rotation_compliance``), the
  paper's rows for a planar arm.

For a link *between* two obstacles, normal rows are not enough. The two points face each other
across the link, their normal rows are (nearly) opposite, ``n^T Jv_P1 ~ -n^T Jv_P2``, and together
constrain one direction, leaving the link free to turn about them; the link's ends then swing into
the boxes (``experiments.obstacle_scene`` measures it; the README quotes the figures). Use
``axes="planar"`` there.

**The law** (``d`` the signed distance; ``d_act = activation_distance``, ``d_full = full_distance``):
the closeness ``r(d) = clip((d_act - d) / (d_act - d_full), 0, 1)`` (0 at activation, 1 at and
below the full-effect distance, and in contact) sets

* the normal compliance, geometrically between ``far_compliance`` at activation and
  ``normal_compliance`` at full effect: ``c(d) = c_far^(1 - r) c_near^r`` [m/N]; the stiffness
  ``1/c`` grows by the factor ``c_far / c_near`` (default 10) as the link closes in, constant below
  ``d_full``;
* the weight of the point's rows in eq. (11), the same way: ``w(d) = w_far^(1 - r) w_near^r``
  (default 1 -> 10: near an obstacle the point takes priority over the end-point where the
  problem is over-constrained or singular; with full row rank ``W`` does not matter);
* the fade factor ``alpha(d) = 3 r^2 - 2 r^3`` in [0, 1] (smoothstep: zero value and slope at
  activation, one with zero slope at full effect).

**Fading in and out.** A point cannot enter ``J`` gradually: ``MultiPointCompliance`` blends the
joint stiffness over subsets of the active points (:mod:`~multipoint_ctrl.core.blend`, ``blend`` and
``max_fading`` here choose how). A point that appears has ``alpha = 0`` and changes nothing, to the
last bit. Each ``K(S)`` is continuous in ``q`` where the solver is (the exact one away from rank
changes, :class:`~multipoint_ctrl.core.continuous.ContinuousSolver` everywhere) and the closest
point moves continuously; the blend is then continuous too.

What does *not* stay continuous: the closest point of two parallel faces (a planar link beside a
box aligned with it, as in the paper's scene) is not unique; Coal returns one of them, and it can
switch from one end of the overlap to the other when the link turns through parallel. The point's
row (its lever arm), not its fade, then jumps. The fade does not smooth that; the measured size of
such jumps is reported by ``experiments.obstacle_scene``.

The returned :class:`~multipoint_ctrl.core.solution.ComplianceSolution` is truthful: ``K_joint`` is the
blend, ``C_joint`` its inverse; ``C_achieved = J C_joint J^T``, ``rank``, ``case``, ``J_a``, ``J_b``,
``singular_values`` and ``cost`` are those of the stacked ``J`` (static rows, then the points used, in
the scene's pair order) against their ``C*`` and ``W`` at full weight. The points of the last solve
are in ``source.last_points`` and the blend in ``source.last_blend``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from ..core import validate as V
from ..core.blend import BLENDS, BlendInfo
from ..core.points import CompliancePoint
from ..errors import InputError
from .obstacles import MESH_MODES, ClosestPoint, Obstacle, ObstacleScene, check_obstacles
from .robot_model import RobotModel
from .sources import BoundPointSource, PointSource

__all__ = [
    "ObstaclePoints",
    "ObstaclePointSource",
    "ActivePoint",
    "BlendInfo",
    "OBSTACLE_AXES",
    "BLENDS",
]

#: The rows an obstacle point can control, as indices into the task twist (vx, vy, vz, wx, wy, wz);
#: y (index 1) is the normal.
OBSTACLE_AXES: dict[str, tuple[int, ...]] = {"normal": (1,), "translation": (0, 1, 2), "planar": (0, 1, 5)}

#: A link deeper than this [m] inside an obstacle raises an error (a query that fails, with no
#: finite answer, is skipped and counted in ``stats["invalid"]``).
MAX_PENETRATION = 1.0


def _pos(value: Any, name: str, unit: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a positive number [{unit}], got {value!r}") from None
    if not math.isfinite(x) or x <= 0.0:
        raise InputError(f"{name}: expected a positive finite number [{unit}], got {x!r}")
    return x


@dataclass(frozen=True, eq=False)
class ObstaclePoints(PointSource):
    """A source of virtual end-points at the links' closest points to obstacles (module docstring).

    Args:
        obstacles: :class:`~multipoint_ctrl.kinematics.shapes.Box`, ``Sphere``, ``Cylinder`` specs (distinct names).
        links: the robot's link frames to watch; default every link with collision geometry that
            moves (links welded to the base have a zero Jacobian and are left out).
        activation_distance: ``d_act`` [m]: a pair closer than this gets a point (fading in).
        full_distance: ``d_full`` [m], ``0 <= d_full < d_act``: full effect at and below it;
            default ``d_act / 2``.
        normal_compliance: ``c_near`` [m/N], compliance along the normal at full effect.
        far_compliance: ``c_far`` [m/N], compliance along the normal at activation; default
            ``10 * normal_compliance``.
        weight: ``w_near``, the rows' weight in eq. (11) at full effect (default 10).
        far_weight: ``w_far``, the weight at activation (default 1).
        axes: "normal" (default), "translation" or "planar" (see the module docstring).
        tangent_compliance: compliance along the tangent axes (x, z) of "translation" and x of
            "planar" [m/N].
        rotation_compliance: compliance of the rotation row of "planar" [rad/(N m)].
        blend: "threshold" (default) or "multilinear".
        max_fading: cap on simultaneously fading points of the multilinear blend (``2^cap`` solves).
        name: prefix of the points' names (``"<name>:<link>/<obstacle>"``).
        collision_urdf: the URDF with the links' collision geometry (default the robot's, e.g.
            example-robot-data's ``panda_collision.urdf`` for the Panda).
        meshes: "convex" or "mesh" (see :data:`~multipoint_ctrl.kinematics.obstacles.MESH_MODES`).
        reference: preferred direction of the task z axis (``normal_task_frame``).
    """

    obstacles: Sequence[Obstacle]
    links: Sequence[str] | None = None
    activation_distance: float = 0.1
    full_distance: float | None = None
    normal_compliance: float = 0.01
    far_compliance: float | None = None
    weight: float = 10.0
    far_weight: float = 1.0
    axes: str = "normal"
    tangent_compliance: float = 0.1
    rotation_compliance: float = 0.1
    blend: str = "threshold"
    max_fading: int = 4
    name: str = "obstacles"
    collision_urdf: str | Path | None = None
    meshes: str = "convex"
    reference: Sequence[float] = (0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "obstacles", check_obstacles(self.obstacles))
        if not self.obstacles:
            raise InputError("obstacles: expected at least one Box, Sphere or Cylinder, got none")
        if self.links is not None:
            if isinstance(self.links, str) or not isinstance(self.links, Sequence | tuple | list):
                raise InputError(f"links: expected a sequence of link names or None, got {self.links!r}")
            set_(self, "links", tuple(self.links))
            if not self.links:
                raise InputError("links: expected at least one link name (or None for every link), got none")
        d_act = _pos(self.activation_distance, "activation_distance", "m")
        set_(self, "activation_distance", d_act)
        if self.full_distance is None:
            d_full = d_act / 2
        else:
            try:
                d_full = float(self.full_distance)
            except (TypeError, ValueError):
                raise InputError(
                    f"full_distance: expected a number [m] in [0, activation_distance), got {self.full_distance!r}"
                ) from None
            if not math.isfinite(d_full) or d_full < 0.0 or d_full >= d_act:
                raise InputError(
                    f"full_distance: expected a distance [m] in [0, activation_distance = {d_act:g}), got {d_full!r}"
                )
        set_(self, "full_distance", d_full)
        c_near = _pos(self.normal_compliance, "normal_compliance", "m/N")
        set_(self, "normal_compliance", c_near)
        set_(
            self,
            "far_compliance",
            10.0 * c_near if self.far_compliance is None else _pos(self.far_compliance, "far_compliance", "m/N"),
        )
        set_(self, "weight", _pos(self.weight, "weight", "-"))
        set_(self, "far_weight", _pos(self.far_weight, "far_weight", "-"))
        if not isinstance(self.axes, str) or self.axes not in OBSTACLE_AXES:
            raise InputError(f"axes: expected one of {', '.join(map(repr, OBSTACLE_AXES))}, got {self.axes!r}")
        set_(self, "tangent_compliance", _pos(self.tangent_compliance, "tangent_compliance", "m/N"))
        set_(self, "rotation_compliance", _pos(self.rotation_compliance, "rotation_compliance", "rad/(N m)"))
        if not isinstance(self.blend, str) or self.blend not in BLENDS:
            raise InputError(f"blend: expected one of {', '.join(map(repr, BLENDS))}, got {self.blend!r}")
        if (
            isinstance(self.max_fading, bool)
            or not isinstance(self.max_fading, int | np.integer)
            or not 1 <= int(self.max_fading) <= 10
        ):
            raise InputError(f"max_fading: expected an integer in 1..10 (2^max_fading solves), got {self.max_fading!r}")
        set_(self, "max_fading", int(self.max_fading))
        if not isinstance(self.name, str) or not self.name:
            raise InputError(f"name: expected a non-empty string, got {self.name!r}")
        if self.meshes not in MESH_MODES:
            raise InputError(f"meshes: expected one of {', '.join(map(repr, MESH_MODES))}, got {self.meshes!r}")
        if self.collision_urdf is not None and (
            not isinstance(self.collision_urdf, str | Path) or not Path(self.collision_urdf).is_file()
        ):
            raise InputError(f"collision_urdf: expected an existing URDF file or None, got {self.collision_urdf!r}")
        ref = V.vector(self.reference, "reference", 3)
        if not np.linalg.norm(ref) > 0:
            raise InputError("reference: expected a non-zero 3-vector, got [0, 0, 0]")
        set_(self, "reference", tuple(float(x) for x in ref))

    # ------------------------------------------------------------------ the law
    @property
    def rows(self) -> tuple[int, ...]:
        """The rows of each point, as indices into the task twist (:data:`OBSTACLE_AXES` of ``axes``)."""
        return OBSTACLE_AXES[self.axes]

    def closeness(self, distance: npt.ArrayLike) -> np.ndarray | float:
        """``r(d) = clip((d_act - d) / (d_act - d_full), 0, 1)`` of ``distance`` [m]."""
        d_act, d_full = self.activation_distance, self.full_distance
        assert d_full is not None  # __post_init__ resolves the default
        r = np.clip(
            (d_act - np.asarray(distance, dtype=float)) / (d_act - d_full),
            0.0,
            1.0,
        )
        return float(r) if r.ndim == 0 else r

    def fade(self, distance: npt.ArrayLike) -> np.ndarray | float:
        """``alpha(d) = 3 r^2 - 2 r^3``: 0 at and beyond activation, 1 at and below full effect."""
        r = np.asarray(self.closeness(distance))
        a = r * r * (3.0 - 2.0 * r)
        return float(a) if a.ndim == 0 else a

    def compliance_at(self, distance: npt.ArrayLike) -> np.ndarray | float:
        """Normal compliance ``c(d) = c_far^(1 - r) c_near^r`` [m/N]."""
        c_far = self.far_compliance
        assert c_far is not None  # __post_init__ resolves the default
        r = np.asarray(self.closeness(distance))
        c = c_far ** (1.0 - r) * self.normal_compliance**r
        return float(c) if c.ndim == 0 else c

    def weight_at(self, distance: npt.ArrayLike) -> np.ndarray | float:
        """Weight ``w(d) = w_far^(1 - r) w_near^r`` of the point's rows."""
        r = np.asarray(self.closeness(distance))
        w = self.far_weight ** (1.0 - r) * self.weight**r
        return float(w) if w.ndim == 0 else w

    def law(self, d: float) -> tuple[float, float, float]:
        """``(alpha, c, w)`` at one distance ``d`` [m] (scalar arithmetic; the per-step path)."""
        d_full, c_far = self.full_distance, self.far_compliance
        assert d_full is not None and c_far is not None  # __post_init__ resolves the defaults
        r = (self.activation_distance - d) / (self.activation_distance - d_full)
        r = 0.0 if r < 0.0 else (1.0 if r > 1.0 else r)
        return (
            r * r * (3.0 - 2.0 * r),
            c_far ** (1.0 - r) * self.normal_compliance**r,
            self.far_weight ** (1.0 - r) * self.weight**r,
        )

    def bind(self, robot: RobotModel) -> ObstaclePointSource:
        """The source on ``robot`` (``MultiPointCompliance`` calls this with its copy of the robot)."""
        return ObstaclePointSource(self, robot)

    def __repr__(self) -> str:
        return (
            f"ObstaclePoints({self.name!r}, obstacles={[o.name for o in self.obstacles]}, "
            f"links={'all' if self.links is None else list(self.links)}, axes={self.axes!r}, "
            f"d_act={self.activation_distance:g} m, d_full={self.full_distance:g} m, "
            f"c={self.far_compliance:g}->{self.normal_compliance:g} m/N, w={self.far_weight:g}->{self.weight:g}, "
            f"blend={self.blend!r})"
        )


@dataclass(frozen=True, eq=False)
class ActivePoint:
    """One obstacle-driven virtual end-point at one configuration.

    Attributes:
        name: ``"<source name>:<link>/<obstacle>"``.
        closest: the :class:`~multipoint_ctrl.kinematics.obstacles.ClosestPoint` it sits at (``p_LP`` its offset
            on frame ``closest.link``).
        alpha: fade factor in (0, 1].
        R_WT: task frame (y along ``closest.normal_W``).
        rows: its rows of the task twist (vx, vy, vz, wx, wy, wz).
        jacobian: its rows of ``J`` (l x m), in the task frame.
        compliance: its block of ``C*`` (l x l, diagonal) [m/N, rad/(N m)].
        weight: its diagonal of ``W`` (l,).
    """

    name: str
    closest: ClosestPoint
    alpha: float
    R_WT: np.ndarray
    rows: tuple[int, ...]
    jacobian: np.ndarray = field(repr=False)
    compliance: np.ndarray = field(repr=False)
    weight: np.ndarray = field(repr=False)

    @property
    def distance(self) -> float:
        """Signed distance [m] of the link to the obstacle (negative: minus the penetration depth)."""
        return self.closest.distance

    def as_compliance_point(self) -> CompliancePoint:
        """The static :class:`~multipoint_ctrl.CompliancePoint` with this point's frame, offset and rows.

        Its task frame, compliance and weight are this point's too, so its rows of ``J`` are this
        point's at this ``q``.
        """
        return CompliancePoint(
            self.name.replace(":", "_").replace("/", "_"),
            self.closest.link,
            offset=self.closest.p_LP,
            axes=self.rows,
            compliance=self.compliance,
            weight=self.weight,
            task_frame=self.R_WT,
        )

    def __repr__(self) -> str:
        return (
            f"ActivePoint({self.name!r}, d={self.distance:.4g} m, alpha={self.alpha:.3g}, "
            f"c={np.diagonal(self.compliance).round(5).tolist()}, w={self.weight.round(4).tolist()})"
        )


class ObstaclePointSource(BoundPointSource):
    """An :class:`ObstaclePoints` bound to a robot: its :class:`ObstacleScene` and per-``q`` points.

    Attributes:
        spec: the :class:`ObstaclePoints`.
        scene: the :class:`ObstacleScene` (its own copy of the robot, one forward kinematics per ``q``).
        last_points: the :class:`ActivePoint` s of the last solve.
        last_blend: the :class:`BlendInfo` of the last solve (None where no point was active).
        stats: counters: ``solves`` (subset solves), ``capped`` (multilinear solves beyond
            ``max_fading``), ``invalid`` (pairs skipped: Coal gave no separating direction or no
            finite penetration, see :data:`multipoint_ctrl.kinematics.obstacles.EPA_TOLERANCE`).
    """

    def __init__(self, spec: ObstaclePoints, robot: RobotModel) -> None:
        if not isinstance(spec, ObstaclePoints):
            raise InputError(f"spec: expected ObstaclePoints, got {type(spec).__name__}")
        if not isinstance(robot, RobotModel):
            raise InputError(f"robot: expected a RobotModel, got {type(robot).__name__}")
        self.spec = spec
        self.name = spec.name
        self.blend = spec.blend
        self.max_fading = spec.max_fading
        links = spec.links
        if links is None:
            probe = ObstacleScene(robot, spec.obstacles, collision_urdf=spec.collision_urdf, meshes=spec.meshes)
            model = probe.robot.model
            body = probe.robot.frame_id
            links = [ln for ln in probe.available_links if model.frames[body(ln, frame_type="body")].parentJoint != 0]
            if not links:
                raise InputError("links: expected links with collision geometry that move, got none in the robot")
        self.scene = ObstacleScene(robot, spec.obstacles, links, collision_urdf=spec.collision_urdf, meshes=spec.meshes)
        model = self.scene.robot.model
        for i, ln in enumerate(self.scene.links):
            if model.frames[self.scene.robot.frame_id(ln, frame_type="body")].parentJoint == 0:
                raise InputError(
                    f"links[{i}]: expected a link that moves, got {ln!r}, which is fixed to the base "
                    "(its Jacobian is zero)"
                )
        self._fid = {ln: self.scene.robot.frame_id(ln, frame_type="body") for ln in self.scene.links}
        self.m = self.scene.robot.nv
        self._rows = list(spec.rows)
        self._reference = np.asarray(spec.reference, dtype=float) / np.linalg.norm(spec.reference)
        self.last_points: list[ActivePoint] = []
        self.last_blend: BlendInfo | None = None
        self.stats = {"solves": 0, "capped": 0, "invalid": 0}

    def observe_blend(self, info: BlendInfo | None) -> None:
        """Keep how the last solve blended (``last_blend``) and count its solves."""
        self.last_blend = info
        if info is not None:
            self.stats["solves"] += info.n_solves
            self.stats["capped"] += int(info.capped)

    def active_points(self, q: np.ndarray) -> list[ActivePoint]:
        """The points at ``q`` (validated): one per (link, obstacle) pair closer than the activation distance."""
        spec = self.spec
        closest = self.scene.closest_points(q)
        robot = self.scene.robot  # updated at q by closest_points
        out: list[ActivePoint] = []
        for c in closest:
            if not c.distance < spec.activation_distance:
                continue
            sane = np.linalg.norm(c.normal_W) > 0.5 and np.all(np.abs(c.p_WP) < 1e3) and c.distance > -1e3
            if sane and not c.distance > -MAX_PENETRATION:
                raise InputError(
                    f"obstacles: expected obstacles outside the links, got link {c.link!r} {-c.distance:.3g} m inside "
                    f"obstacle {c.obstacle!r} at q = {np.round(q, 4).tolist()} (deeper than MAX_PENETRATION = "
                    f"{MAX_PENETRATION} m, where no virtual point can push it out): move or shrink the obstacle, "
                    "or leave the link out (links=...)"
                )
            if not sane:  # Coal's EPA failed, or no separating direction
                self.stats["invalid"] += 1
                continue
            alpha, c_n, w_n = spec.law(c.distance)
            if alpha <= 0.0:
                continue
            J6 = robot.point_jacobian(self._fid[c.link], c.p_WP)
            Jv, Jw = J6[:3], J6[3:]
            R = _task_frame(c.normal_W, self._reference)
            if spec.axes == "normal":
                rows = (c.normal_W @ Jv)[None, :]
                comp = np.array([c_n])
            else:
                T = np.vstack((R.T @ Jv, R.T @ Jw))
                rows = T[self._rows]
                comp = (
                    np.array([spec.tangent_compliance, c_n, spec.tangent_compliance])
                    if spec.axes == "translation"
                    else np.array([spec.tangent_compliance, c_n, spec.rotation_compliance])
                )
            w = np.full(len(self._rows), w_n)
            out.append(
                ActivePoint(
                    f"{spec.name}:{c.link}/{c.obstacle}", c, float(alpha), R, tuple(self._rows), rows, np.diag(comp), w
                )
            )
        self.last_points = out
        return out

    def __repr__(self) -> str:
        return f"ObstaclePointSource({self.spec!r}, pairs={len(self.scene.pairs)})"


def _task_frame(n: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """:func:`~multipoint_ctrl.kinematics.obstacles.normal_task_frame` of a unit ``n`` and a unit ``ref``.

    Without the argument checks (the per-step path; the same arithmetic and the same fallback).
    """
    z = ref - (ref @ n) * n
    nz = math.sqrt(z @ z)
    if nz < 1e-6:
        r = np.eye(3)[int(np.argmin(np.abs(n)))]
        z = r - (r @ n) * n
        nz = math.sqrt(z @ z)
    z = z / nz
    x = np.array([n[1] * z[2] - n[2] * z[1], n[2] * z[0] - n[0] * z[2], n[0] * z[1] - n[1] * z[0]])
    return np.column_stack([x, n, z])
