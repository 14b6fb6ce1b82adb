"""The arm as a Drake MultibodyPlant, made from the same URDF as its Pinocchio model.

``add_arm_plant`` parses ``robot.urdf_path`` into a plant, welds the URDF's root link to the world
(a root link named ``world`` is Drake's world already), fixes the joints Pinocchio locked (grippers,
mimic joints, a torso) at their lock positions, zeroes the URDF's joint damping unless asked to keep
it (Pinocchio's ``M(q)`` and ``g(q)`` know none), drops collision geometry unless asked for it, and
adds an actuator to every joint of ``q`` that has no URDF ``<transmission>``.
:func:`drake_frame` finds the Drake frame of a Pinocchio frame name and :class:`JointMap` maps
Pinocchio's joint order to Drake's state and actuator order, refusing a plant with positions the
controller does not drive (a floating base, a free body, an unlocked gripper).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, ModelInstanceIndex

from ..errors import FrameNotFound, InputError, JointDampingNotice
from ..kinematics import urdf as U
from ..kinematics.robot_model import RobotModel
from ..notices import notify
from .models import DRAKE_MODELS_PACKAGE

#: Drake's URDF extensions (``<drake:rotor_inertia>``, ``<drake:gear_ratio>``, ...) are read by their
#: prefix: the edited text must write them as ``drake:``, not as ElementTree's ``ns0:``.
ET.register_namespace("drake", "http://drake.mit.edu")

__all__ = [
    "add_arm_plant",
    "urdf_for_drake",
    "root_link",
    "drake_frame",
    "JointMap",
    "JointDampingNotice",
    "JOINT_DAMPING",
]

#: ``joint_damping`` of :func:`add_arm_plant`: "zero" (Drake's joints undamped, as Pinocchio's
#: dynamics; a :class:`JointDampingNotice` on this module's logger says what the URDF had) or
#: "urdf" (Drake applies the URDF's damping, which ``robot.joint_damping`` reports).
JOINT_DAMPING = ("zero", "urdf")


def root_link(urdf_text: str) -> str:
    """The URDF's root link: the one link that is no joint's child.

    Args:
        urdf_text: the URDF as text.

    Returns:
        The root link's name.

    Raises:
        InputError: the URDF has no root link or several.
    """
    return U.root_link(U.parse_urdf(urdf_text, text=True))


def _fold_lock(joint: ET.Element, value: float) -> None:
    """Make ``joint`` fixed at ``value`` [rad or m]: its motion folded into its ``<origin>``."""
    if value != 0.0:
        origin = joint.find("origin")
        if origin is None:
            origin = ET.SubElement(joint, "origin")
        xyz: Any = np.array([float(x) for x in (origin.get("xyz") or "0 0 0").split()])
        rpy: Any = np.array([float(x) for x in (origin.get("rpy") or "0 0 0").split()])
        axis_el = joint.find("axis")
        axis: Any = np.array(
            [float(x) for x in ((axis_el.get("xyz") if axis_el is not None else None) or "1 0 0").split()]
        )
        axis = axis / np.linalg.norm(axis)
        X_PJ = RigidTransform(RollPitchYaw(rpy), xyz)  # Any above: pydrake's stubs match no numpy array
        if joint.get("type") == "prismatic":
            motion = RigidTransform(value * axis)
        else:
            motion = RigidTransform(RotationMatrix(AngleAxis(value, axis)))
        X = X_PJ.multiply(motion)
        origin.set("xyz", " ".join(repr(float(x)) for x in X.translation()))
        origin.set("rpy", " ".join(repr(float(x)) for x in RollPitchYaw(X.rotation()).vector()))
    joint.set("type", "fixed")
    for tag in ("axis", "limit", "mimic", "dynamics", "safety_controller", "calibration"):
        for child in joint.findall(tag):
            joint.remove(child)


def _rename_clashing_materials(root: ET.Element) -> None:
    """Give a new name to each material that redefines an earlier one differently (Drake refuses those)."""
    seen: dict[str, str] = {}
    for k, mat in enumerate(root.iter("material")):
        name = mat.get("name")
        body = "".join(ET.tostring(c, encoding="unicode") for c in mat)
        if not name or not body.strip():
            continue  # a reference to a material defined elsewhere
        if name in seen and seen[name] != body:
            mat.set("name", f"{name}__{k}")
        else:
            seen.setdefault(name, body)


def urdf_for_drake(
    robot: RobotModel, *, collisions: bool = False, visuals: bool = True, joint_damping: str = "zero"
) -> str:
    """The text of ``robot``'s URDF, edited for Drake.

    Joints in ``robot.locked_joints`` become ``fixed`` at ``robot.lock_positions``; ``<mimic>`` tags
    of fixed joints go (Drake refuses them); without ``collisions`` every ``<collision>`` element
    is removed, without ``visuals`` every ``<visual>``; materials that redefine a name differently
    are renamed; with ``joint_damping="zero"`` the joints' ``<dynamics>`` go; tags Drake ignores
    with a warning (``<safety_controller>``, ``<calibration>``, ``<mechanicalReduction>``: the
    controller commands joint torques) are removed; relative mesh file names become absolute, so
    that the text parses from anywhere.

    Args:
        robot: the arm, loaded from a URDF.
        collisions: keep the ``<collision>`` elements.
        visuals: keep the ``<visual>`` elements.
        joint_damping: "zero" or "urdf" (:data:`JOINT_DAMPING`).

    Returns:
        The edited URDF text.

    Raises:
        InputError: ``robot`` was not loaded from a URDF, or ``joint_damping`` is unknown.
    """
    if robot.urdf_path is None:
        raise InputError(f"mp.robot.urdf_path: expected the URDF the robot was loaded from, got None ({robot.name!r})")
    if joint_damping not in JOINT_DAMPING:
        raise InputError(f"joint_damping: expected one of {JOINT_DAMPING}, got {joint_damping!r}")
    path = Path(robot.urdf_path)
    root = U.parse_urdf(path)
    locked = set(robot.locked_joints)
    for joint in root.findall("joint"):
        name = joint.get("name")
        if name in locked:
            _fold_lock(joint, robot.lock_positions.get(name or "", 0.0))
        elif joint.get("type") == "fixed":
            for child in joint.findall("mimic"):
                joint.remove(child)
        for tag in ("safety_controller", "calibration"):  # Drake ignores these, with a warning per joint
            for child in joint.findall(tag):
                joint.remove(child)
        if joint_damping == "zero" and joint.get("type") != "fixed":
            for child in joint.findall("dynamics"):
                joint.remove(child)
    moving = {j.get("name") for j in root.findall("joint") if j.get("type") != "fixed"}
    for tr in root.findall("transmission"):  # one of a fixed or absent joint makes Drake warn or fail
        j = tr.find("joint")
        if j is not None and j.get("name") not in moving:
            root.remove(tr)
    for el in root.iter():
        for child in el.findall("mechanicalReduction"):
            el.remove(child)
    for link in root.findall("link"):
        for tag, keep in (("collision", collisions), ("visual", visuals)):
            if not keep:
                for c in link.findall(tag):
                    link.remove(c)
    _rename_clashing_materials(root)
    for mesh in root.iter("mesh"):
        fn = mesh.get("filename", "")
        if fn and "://" not in fn and not Path(fn).is_absolute():
            mesh.set("filename", (path.parent / fn).resolve().as_uri())  # Drake takes no bare path in a string
    return ET.tostring(root, encoding="unicode")


def _add_package_dirs(parser: Parser, package_dirs: Iterable[str | Path]) -> None:
    """Make ``package://NAME/...`` resolve as Pinocchio's ``package_dirs`` do: ``DIR/NAME/...``.

    A ``drake_models`` folder among them replaces Drake's default entry of that name (a remote
    archive, downloaded on first use): the robot was loaded from those files.
    """
    pm = parser.package_map()
    for entry in package_dirs:
        d = Path(entry)
        if not d.is_dir():
            continue
        for sub in sorted(d.iterdir()):
            if not sub.is_dir():
                continue
            if sub.name == DRAKE_MODELS_PACKAGE and pm.Contains(sub.name):
                pm.Remove(sub.name)
            if not pm.Contains(sub.name):
                pm.Add(sub.name, sub)


def _range(values: list[float]) -> str:
    lo, hi = min(values), max(values)
    return f"{lo:g}" if lo == hi else f"{lo:g}-{hi:g}"


def _damping_notice(robot: RobotModel, joint_damping: str) -> None:
    """One :class:`JointDampingNotice` per URDF and joints: what the Drake plant leaves out, in one line."""
    if robot.urdf_path is None or joint_damping != "zero":
        return
    info = U.joints(U.parse_urdf(robot.urdf_path))
    kept = [info[n] for n in robot.joint_names if n in info]
    damped = [j.damping for j in kept if j.damping != 0.0]
    friction = [j.friction for j in kept if j.friction != 0.0]
    if not (damped or friction):
        return
    parts = []
    if damped:
        parts.append(f"damping of {len(damped)} of its {len(kept)} joints ({_range(damped)} N m s/rad)")
    if friction:
        parts.append(f"friction of {len(friction)} ({_range(friction)} N m)")
    notify(
        __name__,
        JointDampingNotice,
        (str(robot.urdf_path), tuple(robot.joint_names)),
        f"{robot.name}: the URDF's joint {' and '.join(parts)} is left out of the Drake plant, as Pinocchio's "
        "dynamics have none; add_arm_plant(..., joint_damping='urdf') keeps the damping (robot.joint_damping "
        "reports it). Logged once per arm.",
    )


def add_arm_plant(
    plant: MultibodyPlant,
    robot: RobotModel,
    *,
    collisions: bool = False,
    visuals: bool = True,
    joint_damping: str = "zero",
) -> ModelInstanceIndex:
    """Add ``robot``'s URDF to an unfinalised ``plant``, base welded, every joint of ``q`` actuated.

    Args:
        plant: a MultibodyPlant that is not finalized; the caller finalises it.
        robot: the arm, loaded from a URDF.
        collisions: keep the URDF's collision geometry.
        visuals: keep the URDF's visual geometry (False where Drake cannot read a URDF's visuals).
        joint_damping: "zero" (default: Drake's joints undamped like Pinocchio's dynamics; when the
            URDF had damping or friction, a :class:`JointDampingNotice` on the logger
            ``multipoint_ctrl.drake.plant``, once per arm) or "urdf" (Drake applies
            the URDF's damping; ``robot.joint_damping`` holds the same values).

    Returns:
        The arm's model instance.

    Raises:
        InputError: the Drake model lacks a joint of ``robot``.
    """
    text = urdf_for_drake(robot, collisions=collisions, visuals=visuals, joint_damping=joint_damping)
    _damping_notice(robot, joint_damping)
    parser = Parser(plant)
    _add_package_dirs(parser, robot.package_dirs)
    (instance,) = parser.AddModelsFromString(text, "urdf")
    base = root_link(text)
    if base != "world":  # Drake makes a root link named world its world body: nothing to weld
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(base, instance))
    actuated = set()
    for a in plant.GetJointActuatorIndices():  # (per instance, only after Finalize)
        joint = plant.get_joint_actuator(a).joint()
        if joint.model_instance() == instance:
            actuated.add(joint.name())
    for name in robot.joint_names:
        if not plant.HasJointNamed(name, instance):
            raise InputError(f"mp.robot: expected joint {name!r} in the Drake model of {robot.name!r}, found none")
        if name not in actuated:
            joint = plant.GetJointByName(name, instance)
            plant.AddJointActuator(f"{name}_actuator", joint)
    return instance


def _instance_name(plant: MultibodyPlant, instance: ModelInstanceIndex) -> str:
    return plant.GetModelInstanceName(instance)


def _arm_instance(
    plant: MultibodyPlant, robot: RobotModel, model_instance: ModelInstanceIndex | str | None
) -> ModelInstanceIndex:
    """The model instance that holds ``robot``'s joints: the one given (by index or name), or the one found by name."""
    names = robot.joint_names
    if model_instance is not None:
        if isinstance(model_instance, str):
            if not plant.HasModelInstanceNamed(model_instance):
                known = [_instance_name(plant, ModelInstanceIndex(i)) for i in range(plant.num_model_instances())]
                raise InputError(
                    f"model_instance: expected one of the plant's model instances {known}, got {model_instance!r}"
                )
            instance = plant.GetModelInstanceByName(model_instance)
        elif isinstance(model_instance, ModelInstanceIndex):
            if int(model_instance) >= plant.num_model_instances():
                raise InputError(
                    f"model_instance: expected a model instance of the plant (0..{plant.num_model_instances() - 1}), "
                    f"got {int(model_instance)}"
                )
            instance = model_instance
        else:
            raise InputError(
                "model_instance: expected a ModelInstanceIndex or a model instance name, got "
                f"{type(model_instance).__name__}"
            )
        missing = [n for n in names if not plant.HasJointNamed(n, instance)]
        if missing:
            raise InputError(
                f"model_instance: expected the instance that holds the joints of mp.robot, got "
                f"{_instance_name(plant, instance)!r}, which lacks {missing}"
            )
        return instance
    holders: dict[str, list[ModelInstanceIndex]] = {n: [] for n in names}
    for j in plant.GetJointIndices():
        joint = plant.get_joint(j)
        if joint.name() in holders:
            holders[joint.name()].append(joint.model_instance())
    missing = [n for n, where in holders.items() if not where]
    if missing:
        raise InputError(f"plant: expected a joint named {missing[0]!r} (a joint of mp.robot), found none")
    candidates = set.intersection(*(set(where) for where in holders.values()))
    if len(candidates) > 1:
        found = sorted(_instance_name(plant, i) for i in candidates)
        raise InputError(
            f"model_instance: expected one model instance with the joints of mp.robot, got {len(found)}: {found}; "
            "give model_instance= (an index or a name) to choose the arm"
        )
    if not candidates:
        spread = {n: sorted(_instance_name(plant, i) for i in where) for n, where in holders.items()}
        raise InputError(f"plant: expected the joints of mp.robot in one model instance, got them spread: {spread}")
    return next(iter(candidates))


def _check_driven(plant: MultibodyPlant, robot: RobotModel, instance: ModelInstanceIndex) -> None:
    """Refuse an arm's instance with positions ``robot``'s joints do not cover: a floating base, a loose joint.

    Other model instances (a gripper, a table, free objects) are not the controller's: they are not checked.
    """
    ours = set(robot.joint_names)
    floating = sorted(
        plant.get_body(b).name()
        for b in plant.GetFloatingBaseBodies()
        if plant.get_body(b).model_instance() == instance
    )
    loose = []
    for j in plant.GetJointIndices(instance):  # not range(num_joints()): removed joints leave gaps
        joint = plant.get_joint(j)
        if joint.num_positions() == 0 or joint.name() in ours:
            continue
        child = joint.child_body()
        if child.is_floating_base_body() or (joint.num_positions() >= 6 and joint.parent_body().index() == 0):
            if child.name() not in floating:
                floating.append(child.name())
        else:
            loose.append(f"{joint.name()!r} ({joint.type_name()}, {joint.num_positions()} positions)")
    if floating:
        raise InputError(
            f"plant: expected every body of the arm's model instance welded to the world or moved by a joint of "
            f"mp.robot, got free (floating) bodies {floating}: the controller cannot hold them (an arm whose base is "
            f"free falls). Weld the base before Finalize: plant.WeldFrames(plant.world_frame(), "
            f"plant.GetFrameByName({floating[0]!r})), or build the plant with "
            "multipoint_ctrl.drake.add_arm_plant(plant, mp.robot)"
        )
    if loose:
        raise InputError(
            f"plant: expected only the joints of mp.robot ({len(ours)}) to move in the arm's model instance "
            f"{_instance_name(plant, instance)!r}, got joints the controller does not drive: {', '.join(loose)}. "
            "Lock them in both models: RobotModel.from_urdf(path, joints=[the arm's joints]) locks the others, and "
            "add_arm_plant(plant, robot) makes them fixed in Drake; or put them in a model instance of their own"
        )


def drake_frame(
    plant: MultibodyPlant, name: str, instance: ModelInstanceIndex | None = None, argument: str = "frame"
) -> Frame:
    """The Drake frame that carries Pinocchio frame ``name``.

    URDF links are frames of the same name in both libraries; a Pinocchio joint frame (``"joint3"``)
    is the child link's frame in Drake (a URDF joint frame is its child link's frame); Pinocchio's
    ``"universe"`` is Drake's world frame.

    Args:
        plant: the plant.
        name: a Pinocchio frame name.
        instance: the model instance to look in; default all.
        argument: the argument name that error messages give.

    Returns:
        The Drake frame.

    Raises:
        FrameNotFound: no frame or joint of that name (the message lists the plant's frames).
    """
    if name in ("universe", "world"):
        return plant.world_frame()
    args = (name,) if instance is None else (name, instance)
    if plant.HasFrameNamed(*args):
        return plant.GetFrameByName(*args)
    if plant.HasJointNamed(*args):
        return plant.GetJointByName(*args).frame_on_child()
    raise FrameNotFound(name, _frame_names(plant, instance), argument)


def _frame_names(plant: MultibodyPlant, instance: ModelInstanceIndex | None) -> list[str]:
    if instance is not None:
        return [plant.get_frame(i).name() for i in plant.GetFrameIndices(instance)]
    instances = [ModelInstanceIndex(m) for m in range(plant.num_model_instances())]
    return [plant.get_frame(i).name() for m in instances for i in plant.GetFrameIndices(m)]


@dataclass(frozen=True)
class JointMap:
    """Where each joint of Pinocchio's ``q`` (and ``v``) sits in a Drake plant.

    Attributes:
        q_index: ``x_drake[q_index]`` is Pinocchio's ``q`` (m,).
        v_index: ``x_drake[v_index]`` is Pinocchio's ``v`` (m,) (offsets into the full state).
        u_index: ``u = tau[u_index]`` maps a torque in joint order to the actuation vector (nu,).
        n_state: size of the plant's state ``nq + nv``.
        n_actuation: the plant's number of actuated dofs.
        identity: True where the orders coincide (no indexing is needed).
    """

    q_index: np.ndarray
    v_index: np.ndarray
    u_index: np.ndarray
    n_state: int
    n_actuation: int
    identity: bool

    @classmethod
    def trivial(cls, m: int) -> JointMap:
        """The map of ports laid out as Pinocchio's ``[q; v]`` and ``tau`` (m joints)."""
        i = np.arange(m)
        return cls(i, m + i, i, 2 * m, m, True)

    @classmethod
    def from_plant(
        cls, plant: MultibodyPlant, robot: RobotModel, model_instance: ModelInstanceIndex | str | None = None
    ) -> JointMap:
        """The map of ``robot``'s joints in a finalized ``plant``, matched by name.

        Two layouts:

        * ``model_instance`` given (an index or a name): the arm's instance alone, the layout of
          ``plant.get_state_output_port(model_instance)`` and ``plant.get_actuation_input_port(model_instance)``
          (a station's ``<arm>.state_estimated`` and ``<arm>.torque``). Other instances (a gripper, a
          table, objects) may hold anything.
        * None: the plant's full state and actuation, the arm being the one instance that holds every
          joint of ``robot``. Other instances may move (a free object, a gripper's passive joints)
          but may have no actuators: the full actuation vector would need their commands.

        Args:
            plant: a finalized MultibodyPlant; the arm's instance has a joint of each name in
                ``robot.joint_names`` (one position and one velocity each, one actuator each) and no
                other moving joint, and its base is welded.
            robot: the Pinocchio model.
            model_instance: the arm's model instance (a ``ModelInstanceIndex`` or its name), or None.

        Returns:
            The map.

        Raises:
            InputError: the plant is not finalized, does not match ``robot``, holds the arm's joints in
                several instances (give ``model_instance``), or has what the controller cannot drive:
                a free base, a loose joint in the arm's instance, an arm joint without its actuator,
                actuators of other instances in the full layout.
        """
        if not isinstance(plant, MultibodyPlant):
            raise InputError(f"plant: expected a pydrake MultibodyPlant, got {type(plant).__name__}")
        if not plant.is_finalized():
            raise InputError("plant: expected a finalized MultibodyPlant, got one that is not finalized")
        instance = _arm_instance(plant, robot, model_instance)
        _check_driven(plant, robot, instance)
        names = robot.joint_names
        joints = [plant.GetJointByName(name, instance) for name in names]
        for name, joint in zip(names, joints, strict=True):
            if joint.num_positions() != 1 or joint.num_velocities() != 1:
                raise InputError(
                    f"plant: expected joint {name!r} with one position and one velocity, "
                    f"got {joint.num_positions()} and {joint.num_velocities()}"
                )
        nq, nv = plant.num_positions(), plant.num_velocities()
        per_instance = model_instance is not None
        if per_instance:
            # where each of the plant's positions and velocities sits in the instance's own vectors
            q_all: Any = np.arange(nq, dtype=float)  # Any: pydrake's stubs match no numpy array
            v_all: Any = np.arange(nv, dtype=float)
            q_local = {int(k): i for i, k in enumerate(plant.GetPositionsFromArray(instance, q_all))}
            v_local = {int(k): i for i, k in enumerate(plant.GetVelocitiesFromArray(instance, v_all))}
            nq_out, nv_out = plant.num_positions(instance), plant.num_velocities(instance)
            q_list = [q_local[j.position_start()] for j in joints]
            v_list = [nq_out + v_local[j.velocity_start()] for j in joints]
            actuators = list(plant.GetJointActuatorIndices(instance))
            n_actuation = plant.num_actuated_dofs(instance)
        else:
            nq_out, nv_out = nq, nv
            q_list = [j.position_start() for j in joints]
            v_list = [nq + j.velocity_start() for j in joints]
            actuators = list(plant.GetJointActuatorIndices())
            n_actuation = plant.num_actuated_dofs()
        pin_of = {name: k for k, name in enumerate(names)}
        u_list: list[int] = []
        for a in actuators:
            joint = plant.get_joint_actuator(a).joint()
            if joint.model_instance() != instance or joint.name() not in pin_of:
                where = _instance_name(plant, joint.model_instance())
                hint = (
                    f"; give model_instance={_instance_name(plant, instance)!r} and connect the controller to "
                    "plant.get_actuation_input_port(that instance)"
                    if joint.model_instance() != instance
                    else ""
                )
                raise InputError(
                    f"plant: expected actuators only on the joints of mp.robot, got one on {joint.name()!r} "
                    f"(model instance {where!r}){hint}"
                )
            u_list.append(pin_of[joint.name()])
        if sorted(u_list) != list(range(len(names))):
            missing = sorted(set(names) - {names[k] for k in u_list})
            raise InputError(f"plant: expected one actuator per joint of mp.robot, got none on {missing}")
        q_index, v_index, u_index = (np.array(a, dtype=int) for a in (q_list, v_list, u_list))
        m = len(names)
        identity = (
            nq_out == m
            and nv_out == m
            and np.array_equal(q_index, np.arange(m))
            and np.array_equal(v_index, m + np.arange(m))
            and np.array_equal(u_index, np.arange(m))
        )
        return cls(q_index, v_index, u_index, nq_out + nv_out, n_actuation, identity)
