"""RobotModel: a Pinocchio model and its data, with operational frames for compliance points.

The only module of the maths layers that imports Pinocchio. It loads an arm from a URDF (locking the
joints that are not the arm's), places points as ``FrameType.OP_FRAME`` frames on their parent
frames, runs forward kinematics once per configuration and serves every frame's pose and
``LOCAL_WORLD_ALIGNED`` Jacobian from it. Its ``q`` holds one angle (or length) per joint; a
continuous joint's angle becomes Pinocchio's (cos, sin) pair inside.
"""

from __future__ import annotations

import math
import os
import re
import threading
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..core import validate as V
from ..errors import (
    ArmJointsNotice,
    FrameNotFound,
    GravityEffortNotice,
    InputError,
    JointLimitError,
    JointLimitNotice,
)
from ..notices import notify
from . import urdf as U

__all__ = ["RobotModel", "FRAME_TYPES", "NOT_ARM_WORDS"]

_EPS = float(np.finfo(float).eps)

#: The ``frame_type`` names of :meth:`RobotModel.frame_id` and Pinocchio's frame types.
FRAME_TYPES: dict[str, pin.FrameType] = {
    "body": pin.FrameType.BODY,
    "joint": pin.FrameType.JOINT,
    "fixed_joint": pin.FrameType.FIXED_JOINT,
    "op_frame": pin.FrameType.OP_FRAME,
    "sensor": pin.FrameType.SENSOR,
}


#: Joint names that say a joint is not the arm's (matched as words, any case): a gripper, a finger,
#: a wheel. ``from_urdf`` without ``joints=`` keeps them, with an :class:`ArmJointsNotice`.
NOT_ARM_WORDS = ("gripper", "finger", "wheel", "caster", "jaw", "knuckle", "thumb", "claw")
_NOT_ARM = re.compile(r"(^|[^a-z])(" + "|".join(NOT_ARM_WORDS) + r")", re.IGNORECASE)


def _joint_dofs(model: pin.Model) -> list[tuple[str, int, int]]:
    """``(name, nq, nv)`` of each moving joint of ``model``."""
    return [(model.names[i], model.joints[i].nq, model.joints[i].nv) for i in range(1, model.njoints)]


def _check_arm(model: pin.Model) -> None:
    for name, nq, nv in _joint_dofs(model):
        if nv != 1 or nq not in (1, 2):
            raise InputError(
                f"model: expected a fixed-base arm of revolute, continuous and prismatic joints, got joint "
                f"{name!r} ({nq} positions, {nv} velocities): weld the base (a fixed root link) or lock the joint"
            )


def _tell_arm_joints(name: str, urdf: Path, keep: list[str]) -> None:
    """An :class:`ArmJointsNotice` where the joints kept without ``joints=`` include a gripper, finger or wheel."""
    odd = [j for j in keep if _NOT_ARM.search(j)]
    if not odd:
        return
    arm = [j for j in keep if j not in odd]
    notify(
        __name__,
        ArmJointsNotice,
        (str(urdf), tuple(keep)),
        f"{name}: took every moving joint as the arm (q): {keep}, among them "
        f"{', '.join(repr(j) for j in odd)} (a gripper, finger or wheel joint by its name); to lock "
        f"{'it' if len(odd) == 1 else 'them'}, pass RobotModel.from_urdf(..., joints={arm})",
    )


class RobotModel:
    """A Pinocchio ``Model`` with its ``Data``: the arm's kinematics and dynamics in joint angles.

    Args:
        model: a ``pinocchio.Model`` of a fixed-base arm (copied, so that frames added here do not
            leak into it): revolute, continuous and prismatic joints.
        name: a label for reprs and figures.
        urdf_path: the URDF it came from, when it came from one (the Drake layer loads the same file).
        package_dirs: the package folders that resolve that URDF's ``package://`` URIs.
        locked_joints: the URDF's joints that ``model`` has locked (the Drake layer fixes them).
        lock_positions: the angle [rad] (or length [m]) each locked joint is locked at; default 0.
        joint_damping: the URDF's ``<dynamics damping>`` of each joint of ``q`` [N m s/rad]; default 0.

    ``q`` (``nq`` = ``nv`` entries, in the order of :attr:`joint_names`) holds one angle per joint,
    continuous joints included; :meth:`configuration` gives Pinocchio's configuration vector
    (``model.nq`` entries, a (cos, sin) pair per continuous joint).

    Thread safety: :meth:`mass_matrix` and :meth:`gravity` hold :attr:`lock`; the sequence
    :meth:`update` then :meth:`frame_jacobian` or :meth:`frame_pose` shares ``data`` and needs the
    caller to hold :attr:`lock` across it (``MultiPointCompliance`` does).
    """

    def __init__(
        self,
        model: pin.Model,
        name: str | None = None,
        *,
        urdf_path: str | os.PathLike[str] | None = None,
        package_dirs: Iterable[str | os.PathLike[str]] | None = None,
        locked_joints: tuple[str, ...] = (),
        lock_positions: Mapping[str, float] | None = None,
        joint_damping: npt.ArrayLike | None = None,
    ) -> None:
        if not isinstance(model, pin.Model):
            raise InputError(f"model: expected a pinocchio.Model, got {type(model).__name__}")
        _check_arm(model)
        self.model = pin.Model(model)
        self.data = self.model.createData()
        self._dyn_data = self.model.createData()  # dynamics never disturb the kinematics cache
        self.name = name or self.model.name
        self.urdf_path = Path(urdf_path) if urdf_path is not None else None
        self.package_dirs = [str(p) for p in (package_dirs or [])]
        self.locked_joints = tuple(locked_joints)
        self.lock_positions = {j: float((lock_positions or {}).get(j, 0.0)) for j in self.locked_joints}
        nv = self.model.nv
        damping = np.zeros(nv) if joint_damping is None else V.vector(joint_damping, "joint_damping", nv)
        self.joint_damping = np.array(damping, dtype=float)
        self.joint_damping.setflags(write=False)
        #: Held by every per-configuration call of ``MultiPointCompliance`` and by the dynamics here.
        self.lock = threading.RLock()
        self._continuous = self.model.nq != nv
        self._q_neutral = pin.neutral(self.model)
        self._q_cached: np.ndarray | None = None  # q of the last update (Jacobians and frame placements)
        self._q_jac_key: bytes | None = None  # q.tobytes() of the joint Jacobians in data (placements maybe stale)
        self._upper = np.triu(np.ones((nv, nv), dtype=bool))
        lo, hi = np.full(nv, -np.inf), np.full(nv, np.inf)
        for i in range(1, self.model.njoints):
            j = self.model.joints[i]
            if j.nq == 1:
                lo[j.idx_v] = self.model.lowerPositionLimit[j.idx_q]
                hi[j.idx_v] = self.model.upperPositionLimit[j.idx_q]
        self._limits = (lo, hi)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_urdf(
        cls,
        path: str | os.PathLike[str],
        package_dirs: Iterable[str | os.PathLike[str]] | None = None,
        *,
        name: str | None = None,
        joints: Sequence[str] | None = None,
        lock_positions: Mapping[str, float] | None = None,
        check_meshes: bool = True,
    ) -> RobotModel:
        """Load a fixed-base arm from a URDF file (Pinocchio's parser).

        The root link is fixed to the world (whatever its name, ``world`` included).

        Args:
            path: the URDF file.
            package_dirs: folders that hold the packages its ``package://`` URIs name (for
                example-robot-data, ``robots.example_robot_data_root()``); a package found in a
                folder above the URDF needs none.
            name: a label; default the file's stem.
            joints: the arm's joints, the ones ``q`` holds; every other moving joint (a gripper, a
                torso, a head, wheels) is locked (``pin.buildReducedModel``); default every moving joint.
            lock_positions: ``{joint: angle [rad] or length [m]}`` of locked joints; default 0.
            check_meshes: require every mesh the URDF names to be found (Drake draws them); False
                loads the kinematics alone (Drake then needs ``visuals=False``).

        Raises:
            InputError: not a URDF, an unknown joint name, a mimic joint among ``joints``, a mesh
                that no package folder holds.
        """
        urdf = Path(path)
        if not urdf.is_file():
            raise InputError(f"path: expected an existing URDF file, got {str(urdf)!r}")
        root = U.parse_urdf(urdf)
        dirs = U.find_package_dirs(urdf, root, package_dirs or [])
        if check_meshes:
            missing = [uri for uri in U.mesh_uris(root) if U.resolve_mesh(uri, urdf.parent, dirs) is None]
            if missing:
                raise InputError(
                    f"package_dirs: expected folders that hold the URDF's meshes, got {dirs}, where "
                    f"{len(missing)} meshes are missing, e.g. {missing[0]!r}: pass package_dirs=[the folder "
                    "that holds the package] (example-robot-data: robots.example_robot_data_root()), or "
                    "check_meshes=False for the kinematics alone"
                )
        try:
            full = pin.buildModelFromUrdf(str(urdf))
        except (RuntimeError, ValueError) as exc:
            raise InputError(f"path: expected a URDF Pinocchio can parse, got {str(urdf)!r}: {exc}") from None
        info = U.joints(root)
        moving = [n for n, _, _ in _joint_dofs(full)]
        keep = list(moving) if joints is None else cls._check_joint_names(joints, moving)
        for n in keep:
            mimic = info[n].mimic if n in info else None
            if mimic is not None:
                raise InputError(
                    f"joints: expected joints that move on their own, got {n!r}, which mimics {mimic!r}: "
                    f"pass joints=[the arm's joints] without it (it is then locked), e.g. {[j for j in keep if j != n]}"
                )
        locked = tuple(n for n in moving if n not in keep)
        positions = dict(lock_positions or {})
        for j in positions:
            if j not in locked:
                raise InputError(f"lock_positions: expected names of locked joints {list(locked)}, got {j!r}")
        model = full
        if locked:
            angles = np.zeros(full.nv)
            for j, value in positions.items():
                angles[full.joints[full.getJointId(j)].idx_v] = V.finite_scalar(value, f"lock_positions[{j!r}]")
            q_ref = pin.integrate(full, pin.neutral(full), angles)
            model = pin.buildReducedModel(full, [full.getJointId(j) for j in locked], q_ref)
        _check_arm(model)
        if joints is None:
            _tell_arm_joints(name or urdf.stem, urdf, keep)
        # Drake's reflected rotor inertia (<drake:rotor_inertia> x <drake:gear_ratio>^2) is Pinocchio's armature
        for n, value in U.reflected_inertia(root).items():
            if model.existJointName(n):
                joint = model.joints[model.getJointId(n)]
                model.armature[joint.idx_v : joint.idx_v + joint.nv] = value
        damping = [info[n].damping if n in info else 0.0 for n, _, _ in _joint_dofs(model)]
        return cls(
            model,
            name or urdf.stem,
            urdf_path=urdf,
            package_dirs=dirs,
            locked_joints=locked,
            lock_positions=positions,
            joint_damping=damping,
        )

    @staticmethod
    def _check_joint_names(joints: Sequence[str], moving: list[str]) -> list[str]:
        if isinstance(joints, str) or not all(isinstance(j, str) for j in joints):
            raise InputError(f"joints: expected a sequence of joint names, got {joints!r}")
        unknown = [j for j in joints if j not in moving]
        if unknown:
            raise InputError(f"joints: expected names of the URDF's moving joints {moving}, got {unknown}")
        V.distinct_names(joints, "joints", "joint names")
        if not joints:
            raise InputError("joints: expected at least one joint, got none")
        return [j for j in moving if j in joints]  # q follows the URDF's tree order

    def copy(self) -> RobotModel:
        """An independent RobotModel of this model (point frames added so far included), with fresh data."""
        return RobotModel(
            self.model,
            self.name,
            urdf_path=self.urdf_path,
            package_dirs=self.package_dirs,
            locked_joints=self.locked_joints,
            lock_positions=self.lock_positions,
            joint_damping=self.joint_damping,
        )

    # ------------------------------------------------------------------ sizes and names
    @property
    def nq(self) -> int:
        """Size of ``q``: one angle [rad] (or length [m]) per joint, equal to :attr:`nv`."""
        nv: int = self.model.nv
        return nv

    @property
    def nv(self) -> int:
        """Number of joint velocities (columns of a Jacobian)."""
        nv: int = self.model.nv
        return nv

    @property
    def continuous_joints(self) -> list[str]:
        """Names of the continuous joints (Pinocchio's (cos, sin) joints)."""
        return [n for n, nq, _ in _joint_dofs(self.model) if nq == 2]

    @property
    def frame_names(self) -> list[str]:
        """Names of the model's frames, each once, in the order of their first frame.

        A URDF link and a fixed joint of the same name make two Pinocchio frames of that name (a
        ``BODY`` and a ``FIXED_JOINT``); the name is listed once, and :meth:`frame_id` resolves it.
        """
        return list(dict.fromkeys(f.name for f in self.model.frames))

    @property
    def joint_names(self) -> list[str]:
        """Names of the moving joints, in the order of ``q``."""
        return list(self.model.names)[1:]

    @property
    def q_lower(self) -> np.ndarray:
        """Lower joint position limits [rad or m] (a copy; ``-inf`` for continuous joints)."""
        return self._limits[0].copy()

    @property
    def q_upper(self) -> np.ndarray:
        """Upper joint position limits [rad or m] (a copy; ``inf`` for continuous joints)."""
        return self._limits[1].copy()

    @property
    def effort_limits(self) -> np.ndarray:
        """Each joint's effort limit [N m or N] from the URDF (``<limit effort>``); inf where it gives none (or 0)."""
        e = np.array(self.model.effortLimit, dtype=float)
        return np.where((e > 0.0) & (e < 1e300), e, np.inf)

    @property
    def gravity_free(self) -> bool:
        """True where gravity loads no joint at any configuration (``g(q) = 0``).

        An arm whose joints all turn about the vertical (the paper's planar arms, lying in the
        horizontal plane), or move along the horizontal. Judged on ``g`` at the neutral and three
        seeded configurations, against the round-off of ``g`` (100 nv eps times the largest
        gravity torque one body could exert about the base, ``m_b |g0| (1 + |p_b|)``).
        """
        cached: bool | None = getattr(self, "_gravity_free", None)
        if cached is not None:
            return cached
        rng = np.random.default_rng(0)
        lo, hi = self._limits
        lo, hi = np.where(np.isfinite(lo), lo, -math.pi), np.where(np.isfinite(hi), hi, math.pi)
        free = True
        g0 = float(np.linalg.norm(self.model.gravity.linear))
        data = self.model.createData()
        for q in [self.neutral(), *(rng.uniform(lo, hi) for _ in range(3))]:
            g = self.gravity(q)
            pin.forwardKinematics(self.model, data, self.configuration(q))
            scale = sum(
                self.model.inertias[i].mass
                * g0
                * (1.0 + float(np.linalg.norm(data.oMi[i].act(self.model.inertias[i].lever))))
                for i in range(1, self.model.njoints)
            )
            if float(np.max(np.abs(g), initial=0.0)) > 100.0 * self.nv * _EPS * max(scale, 1e-300):
                free = False
                break
        self._gravity_free = free
        return free

    def limit_violations(self, q: npt.ArrayLike) -> list[tuple[str, str, float, float]]:
        """``(joint, "lower" or "upper", limit, value)`` of each joint of ``q`` outside the URDF's limits.

        A joint at its limit is within it (the comparison allows the round-off of the limit itself,
        4 eps max(1, |limit|)); continuous joints have none.
        """
        qa = self.check_q(q)
        lo, hi = self._limits
        out = []
        for k, name in enumerate(self.joint_names):
            v = float(qa[k])
            if v < lo[k] - 4.0 * _EPS * max(1.0, abs(lo[k])):
                out.append((name, "lower", float(lo[k]), v))
            elif v > hi[k] + 4.0 * _EPS * max(1.0, abs(hi[k])):
                out.append((name, "upper", float(hi[k]), v))
        return out

    def check_within_limits(self, q: npt.ArrayLike, name: str = "q_c") -> np.ndarray:
        """``q`` (:meth:`check_q`), refused where a joint lies outside its limits.

        For a configuration the arm must reach and hold: a controller's equilibrium ``q_c``.

        Raises:
            JointLimitError: naming ``name``, each joint outside, its limit and its value.
        """
        qa = self.check_q(q, name)
        bad = self.limit_violations(qa)
        if bad:
            raise JointLimitError(name, bad)
        return qa

    def notice_outside_limits(self, q: npt.ArrayLike, name: str = "q0") -> bool:
        """A :class:`JointLimitNotice` where ``q`` lies outside the limits (a start the arm is pushed back from).

        Returns:
            True where the notice was logged now.
        """
        bad = self.limit_violations(q)
        if not bad:
            return False
        parts = "; ".join(f"{j!r} = {v:.6g} beyond its {side} limit {lim:.6g}" for j, side, lim, v in bad)
        return notify(
            __name__,
            JointLimitNotice,
            (self.name, name, tuple(bad)),
            f"{self.name}: {name} lies outside the URDF's joint limits: {parts} [rad or m]; the limits are not "
            "modelled, so the arm starts where no real one can",
        )

    def gravity_beyond_effort(self, q: npt.ArrayLike) -> dict[str, tuple[float, float]]:
        """``{joint: (g_i(q), effort limit)}`` of each joint whose gravity torque at ``q`` exceeds its limit.

        ``g(q)`` is the torque that holds the arm still at ``q`` [N m or N]; a joint whose motor
        cannot give it sags, whoever commands it (the controller's gravity term, or its spring).
        """
        qa = self.check_q(q)
        g = self.gravity(qa)
        limit = self.effort_limits
        return {n: (float(g[k]), float(limit[k])) for k, n in enumerate(self.joint_names) if abs(g[k]) > limit[k]}

    def notice_gravity_beyond_effort(self, q: npt.ArrayLike, name: str = "q_c") -> bool:
        """A :class:`GravityEffortNotice` where gravity at ``q`` needs more than the effort limits (joints, torques).

        Returns:
            True where the notice was logged now.
        """
        over = self.gravity_beyond_effort(q)
        if not over:
            return False
        parts = ", ".join(f"{j!r} {abs(g):.3g} N m > its effort limit {lim:.3g} N m" for j, (g, lim) in over.items())
        return notify(
            __name__,
            GravityEffortNotice,
            (self.name, name, tuple(np.round(np.asarray(q, dtype=float), 9).tolist())),
            f"{self.name}: holding {name} against gravity needs {parts}; the arm sags there "
            "(a torque limit from the URDF clips it): choose another configuration or check the URDF's masses",
        )

    def frame_id(self, name: str, argument: str = "frame", *, frame_type: str | None = None) -> int:
        """Index of frame ``name``, of type ``frame_type`` when given.

        A name that several frames share (a URDF link and a fixed joint of the same name) means the
        link's ``BODY`` frame; ``frame_type`` (:data:`FRAME_TYPES`: "body", "joint", "fixed_joint",
        "op_frame", "sensor") picks another.

        Raises:
            FrameNotFound: no frame of that name (and type); the message lists the frames.
            InputError: an unknown ``frame_type``, or a name that several frames share, none of
                them a body, without ``frame_type``.
        """
        if not isinstance(name, str):
            raise FrameNotFound(name, self.frame_names, argument)
        if frame_type is not None and frame_type not in FRAME_TYPES:
            raise InputError(f"frame_type: expected one of {', '.join(map(repr, FRAME_TYPES))}, got {frame_type!r}")
        ids = [i for i, f in enumerate(self.model.frames) if f.name == name]
        if frame_type is not None:
            wanted = FRAME_TYPES[frame_type]
            ids = [i for i in ids if self.model.frames[i].type == wanted]
            if not ids:
                raise FrameNotFound(
                    name,
                    [f"{f.name} ({f.type.name.lower()})" for f in self.model.frames],
                    argument,
                    expected=f"a frame of type {frame_type!r} named {name!r}",
                )
        if not ids:
            raise FrameNotFound(name, self.frame_names, argument)
        if len(ids) > 1:
            bodies = [i for i in ids if self.model.frames[i].type == pin.FrameType.BODY]
            if len(bodies) == 1:
                return bodies[0]
            kinds = ", ".join(self.model.frames[i].type.name.lower() for i in ids)
            raise InputError(
                f"{argument}: expected a frame name that names one frame, got {name!r}, which names {len(ids)} "
                f"frames ({kinds}) and no link: pass frame_type= one of them"
            )
        return ids[0]

    def _frame_index(self, frame: int | str) -> int:
        """``frame`` as a frame index: an index, or a name (:meth:`frame_id`)."""
        if isinstance(frame, str):
            return self.frame_id(frame)
        if isinstance(frame, (int, np.integer)) and not isinstance(frame, bool) and 0 <= frame < self.model.nframes:
            return int(frame)
        raise InputError(f"frame: expected a frame name or index (0..{self.model.nframes - 1}), got {frame!r}")

    def add_point_frame(self, name: str, parent: str, offset: npt.ArrayLike = (0.0, 0.0, 0.0)) -> int:
        """Add an ``OP_FRAME`` named ``name`` on frame ``parent`` at ``offset`` [m] (in ``parent``).

        The data is rebuilt (a Model's Data must be made after ``addFrame``).
        """
        if self.model.existFrame(name):
            raise InputError(f"name: expected a new frame name, got {name!r}, which the model already has")
        pid = self.frame_id(parent)
        parent_frame = self.model.frames[pid]
        placement = parent_frame.placement * pin.SE3(np.eye(3), np.asarray(offset, dtype=float))
        frame = pin.Frame(name, parent_frame.parentJoint, pid, placement, pin.FrameType.OP_FRAME)
        with self.lock:
            fid: int = self.model.addFrame(frame, False)
            self.data = self.model.createData()
            self._dyn_data = self.model.createData()
            self._q_cached = None
            self._q_jac_key = None
        return fid

    # ------------------------------------------------------------------ per-configuration
    def check_q(self, q: object, name: str = "q") -> np.ndarray:
        """``q`` as a finite float vector of ``nq`` joint angles; an error naming ``name`` otherwise."""
        return V.vector(q, name, self.nq)

    def configuration(self, q: npt.ArrayLike) -> np.ndarray:
        """Pinocchio's configuration vector (``model.nq``) of joint angles ``q`` (``nq``).

        The same array where every joint has one position; a continuous joint's angle ``a`` becomes
        ``(cos a, sin a)`` (``pin.integrate`` from the neutral configuration).
        """
        qa = np.asarray(q, dtype=float)
        if not self._continuous:
            return qa
        out: np.ndarray = pin.integrate(self.model, self._q_neutral, qa)
        return out

    def angles(self, configuration: npt.ArrayLike) -> np.ndarray:
        """Joint angles ``q`` of a Pinocchio configuration vector (continuous joints in (-pi, pi])."""
        c = np.asarray(configuration, dtype=float)
        if not self._continuous:
            return c.copy()
        out: np.ndarray = pin.difference(self.model, self._q_neutral, c)
        return out

    def update(self, q: npt.ArrayLike) -> None:
        """Forward kinematics, joint Jacobians and frame placements at ``q`` (once per q)."""
        qa = np.asarray(q, dtype=float)
        if self._q_cached is not None and np.array_equal(qa, self._q_cached):
            return
        key = qa.tobytes()
        if key != self._q_jac_key:  # else update_jacobians(q) ran last: the joint placements are at q
            pin.computeJointJacobians(self.model, self.data, self.configuration(qa))
        pin.updateFramePlacements(self.model, self.data)
        self._q_cached = qa.copy()
        self._q_jac_key = key

    def update_jacobians(self, q: np.ndarray) -> None:
        """Joint placements and Jacobians at ``q`` (a validated float vector), not the frame placements.

        Enough for :meth:`frame_jacobian` (``getFrameJacobian`` with ``LOCAL_WORLD_ALIGNED`` composes
        the joint placement with the frame's fixed placement itself; ``data.oMf`` is not read), not
        for :meth:`frame_pose`: after it, :meth:`update` recomputes the placements. The per-step
        path of ``MultiPointCompliance.solve`` where no task frame moves with the arm.
        """
        key = q.tobytes()
        if key == self._q_jac_key:
            return
        pin.computeJointJacobians(self.model, self.data, self.configuration(q) if self._continuous else q)
        self._q_jac_key = key
        self._q_cached = None  # frame placements are not at q

    def frame_jacobian(self, frame: int | str) -> np.ndarray:
        """6 x nv Jacobian (linear; angular), ``LOCAL_WORLD_ALIGNED``, at the last ``update``.

        Args:
            frame: the frame's name or index (:meth:`frame_id`).
        """
        fid = frame if type(frame) is int else self._frame_index(frame)
        J: np.ndarray = pin.getFrameJacobian(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED)
        return J

    def stack_frame_jacobians(self, frame_ids: Sequence[int], out: np.ndarray) -> np.ndarray:
        """Fill ``out`` (6 n x nv) with the frames' 6-row Jacobians (:meth:`frame_jacobian`), stacked.

        After :meth:`update` or :meth:`update_jacobians`; returns ``out``.
        """
        model, data, lwa = self.model, self.data, pin.LOCAL_WORLD_ALIGNED
        for k, fid in enumerate(frame_ids):
            out[6 * k : 6 * k + 6] = pin.getFrameJacobian(model, data, fid, lwa)
        return out

    def point_jacobian(self, frame_id: int, p_WP: np.ndarray) -> np.ndarray:
        """6 x nv Jacobian of the point P of frame ``frame_id``'s body at ``p_WP`` [m] (world), at the last update.

        The frame's ``LOCAL_WORLD_ALIGNED`` Jacobian (:meth:`update`) shifted to P,
        ``Jv_P = Jv_F - [p_WP - p_WF]x Jw_F`` (the angular rows are the frame's).
        """
        J = self.frame_jacobian(frame_id)
        J[:3] -= pin.skew(np.asarray(p_WP, dtype=float) - self.data.oMf[frame_id].translation) @ J[3:]
        return J

    def frame_pose(self, frame: int | str) -> tuple[np.ndarray, np.ndarray]:
        """``(R_WF, p_WF)`` of the frame (its name or index) at the last ``update``."""
        X = self.data.oMf[frame if type(frame) is int else self._frame_index(frame)]
        return X.rotation.copy(), X.translation.copy()

    def mass_matrix(self, q: npt.ArrayLike) -> np.ndarray:
        """Joint-space inertia ``M(q)`` [kg m^2] (Pinocchio CRBA, symmetrised)."""
        with self.lock:
            M = pin.crba(self.model, self._dyn_data, self.configuration(q))  # upper triangle filled
            out: np.ndarray = np.where(self._upper, M, M.T)
        return out

    def gravity(self, q: npt.ArrayLike) -> np.ndarray:
        """Generalised gravity ``g(q)`` [N m]: the torque that holds the arm still against gravity."""
        with self.lock:
            g: np.ndarray = pin.computeGeneralizedGravity(self.model, self._dyn_data, self.configuration(q)).copy()
        return g

    def neutral(self) -> np.ndarray:
        """The model's neutral configuration ``q`` (zero angles)."""
        return self.angles(self._q_neutral)

    def __repr__(self) -> str:
        return f"RobotModel({self.name!r}, nq={self.nq}, joints={self.joint_names})"
