"""The baseline: Salisbury's active stiffness control (1980) as the same solver with the end-point alone.

Pure core (no pydrake): the comparison with multi-point control must differ only in the virtual
points, so the baseline is a :class:`~multipoint_ctrl.MultiPointCompliance` on the same arm with the
same end-point spec, null-space compliance and rank tolerance, and no virtual points.
"""

from __future__ import annotations

from ..errors import InputError
from ..kinematics import robots as _robots
from ..kinematics.multipoint import DEFAULT_NULL_COMPLIANCE, MultiPointCompliance
from ..kinematics.robot_model import RobotModel

__all__ = ["active_stiffness", "bare_robot"]

_SAME = object()


def bare_robot(mp: MultiPointCompliance) -> RobotModel:
    """``mp``'s arm without the ``"mpc:"`` point frames (reloaded from its URDF the way it was made).

    ``mp.robot`` already carries an operational frame per point, so a new ``MultiPointCompliance``
    with a point of the same name cannot be made on it. The bundled arms are reloaded with
    ``robots.load``; another URDF arm with ``RobotModel.from_urdf`` (its ``locked_joints`` locked at
    Pinocchio's neutral configuration). The reloaded joints are checked against ``mp.robot``.
    """
    r = mp.robot
    if r.urdf_path is None:
        raise InputError(
            "mp.robot: expected a robot loaded from a URDF (to rebuild it without the point frames), "
            "got one without urdf_path; pass robot="
        )
    if r.name in _robots.NAMES and r.urdf_path.resolve() == _robots.urdf_path(r.name).resolve():
        bare = _robots.load(r.name)
    else:
        import pinocchio as pin

        full = pin.buildModelFromUrdf(str(r.urdf_path))
        model = full
        if r.locked_joints:
            ids = [full.getJointId(j) for j in r.locked_joints]
            model = pin.buildReducedModel(full, ids, pin.neutral(full))
        bare = RobotModel(
            model, r.name, urdf_path=r.urdf_path, package_dirs=r.package_dirs, locked_joints=r.locked_joints
        )
    a, b = bare.model, r.model
    same = (
        a.njoints == b.njoints
        and list(a.names) == list(b.names)
        and all(
            a.jointPlacements[i] == b.jointPlacements[i] and a.inertias[i] == b.inertias[i] for i in range(a.njoints)
        )
    )
    if not same:
        raise InputError(
            f"mp.robot: expected the arm of its URDF {str(r.urdf_path)!r}, got a model that differs "
            "from it (built or edited in code?); pass robot="
        )
    return bare


def active_stiffness(
    mp: MultiPointCompliance,
    end_point_name: str | None = None,
    null_compliance=_SAME,
    *,
    robot: RobotModel | None = None,
) -> MultiPointCompliance:
    """Salisbury's active stiffness control: ``mp`` with its end-point alone.

    With the end-point's ``l`` rows (``l < m``) the solver is in the under-constrained case and gives
    ``K_j = J_0^T C*_e^{-1} J_0 + (1/n)(I - P)`` (scalar null compliance ``n``): Salisbury's
    ``J^T K_e J`` plus a stiffness ``1/n`` of the self-motion, which ``J^T K_e J`` alone leaves
    unrestrained (its null space is the self-motion). The self-motion term does not change the
    statics of an end-point force (``J_0^T F`` lies in the row space of ``J_0``), so a virtual
    point's static displacement ``J_i C_j J_0^T F`` does not depend on it; it does change the
    dynamics.

    Args:
        mp: the multi-point controller whose baseline this is.
        end_point_name: the end-point; default the first point of ``mp`` (the convention).
        null_compliance: self-motion compliance [rad/(N m)]; default the same as ``mp``'s (or, where
            ``mp`` has none, ``DEFAULT_NULL_COMPLIANCE`` = 0.1, as ``Z = 0`` gives no ``K_j`` here);
            ``None`` is the paper's ``Z = 0``.
        robot: the arm without point frames; default rebuilt from ``mp.robot`` (:func:`bare_robot`).
    """
    if not isinstance(mp, MultiPointCompliance):
        raise InputError(f"mp: expected a MultiPointCompliance, got {type(mp).__name__}")
    name = mp.points[0].name if end_point_name is None else end_point_name
    end = mp.point(name)
    if null_compliance is _SAME:
        null_compliance = mp.null_compliance if mp.null_compliance is not None else DEFAULT_NULL_COMPLIANCE
    if robot is None:
        robot = bare_robot(mp)
    return MultiPointCompliance(robot, [end], null_compliance=null_compliance, rank_tol=mp.rank_tol)
