"""The arm as a Drake MultibodyPlant, made from the same URDF as its Pinocchio model.

``add_arm_plant`` parses ``robot.urdf_path`` into a plant, welds the URDF's root link to the world,
fixes the joints Pinocchio locked (the Panda's fingers), drops collision geometry unless asked for
it (the paper's simulation has no contact, and Drake cannot convexify the Panda's ``.stl``
collision meshes), and adds an actuator to every joint of ``q`` that has no URDF
``<transmission>``. :func:`drake_frame` finds the Drake frame of a Pinocchio frame name and
:class:`JointMap` maps Pinocchio's joint order to Drake's state and actuator order.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, FrameIndex, ModelInstanceIndex

from ..errors import FrameNotFound, InputError
from ..kinematics.robot_model import RobotModel

__all__ = ["add_arm_plant", "urdf_for_drake", "root_link", "drake_frame", "JointMap"]


def root_link(urdf_text: str) -> str:
    """The URDF's root link: the one link that is no joint's child.

    Args:
        urdf_text: the URDF as text.

    Returns:
        The root link's name.

    Raises:
        InputError: the URDF has no root link or several.
    """
    root = ET.fromstring(urdf_text)
    links = [e.get("name", "") for e in root.findall("link")]
    children = {c.get("link") for c in root.findall("joint/child")}
    roots = [name for name in links if name not in children]
    if len(roots) != 1:
        raise InputError(f"robot.urdf_path: expected a URDF with exactly one root link, got {roots}")
    return roots[0]


def urdf_for_drake(robot: RobotModel, *, collisions: bool = False) -> str:
    """The text of ``robot``'s URDF, edited for Drake.

    Joints in ``robot.locked_joints`` become ``fixed`` (at zero, Pinocchio's neutral position for the
    Panda's prismatic fingers, where ``robots.load`` locks them); without ``collisions`` every
    ``<collision>`` element is removed; ``<safety_controller>`` tags (which Drake ignores, warning
    once per joint) are removed; relative mesh file names become absolute, so that the text parses
    from anywhere.

    Args:
        robot: the arm, loaded from a URDF.
        collisions: keep the ``<collision>`` elements.

    Returns:
        The edited URDF text.

    Raises:
        InputError: ``robot`` was not loaded from a URDF.
    """
    if robot.urdf_path is None:
        raise InputError(f"mp.robot.urdf_path: expected the URDF the robot was loaded from, got None ({robot.name!r})")
    path = Path(robot.urdf_path)
    root = ET.fromstring(path.read_text())
    locked = set(robot.locked_joints)
    for joint in root.findall("joint"):
        if joint.get("name") in locked:
            joint.set("type", "fixed")
            for tag in ("axis", "limit", "mimic", "dynamics", "safety_controller", "calibration"):
                for child in joint.findall(tag):
                    joint.remove(child)
    for joint in root.findall("joint"):  # Drake ignores these, with a warning per joint
        for child in joint.findall("safety_controller"):
            joint.remove(child)
    if locked:  # a transmission of a now fixed joint would make Drake fail
        for tr in root.findall("transmission"):
            j = tr.find("joint")
            if j is not None and j.get("name") in locked:
                root.remove(tr)
    if not collisions:
        for link in root.findall("link"):
            for c in link.findall("collision"):
                link.remove(c)
    for mesh in root.iter("mesh"):
        fn = mesh.get("filename", "")
        if fn and "://" not in fn and not Path(fn).is_absolute():
            mesh.set("filename", str((path.parent / fn).resolve()))
    return ET.tostring(root, encoding="unicode")


def _add_package_dirs(parser: Parser, package_dirs: Iterable[str | Path]) -> None:
    """Make ``package://NAME/...`` resolve as Pinocchio's ``package_dirs`` do: ``DIR/NAME/...``."""
    pm = parser.package_map()
    for entry in package_dirs:
        d = Path(entry)
        if not d.is_dir():
            continue
        for sub in sorted(d.iterdir()):
            if sub.is_dir() and not pm.Contains(sub.name):
                pm.Add(sub.name, sub)


def add_arm_plant(plant: MultibodyPlant, robot: RobotModel, *, collisions: bool = False) -> ModelInstanceIndex:
    """Add ``robot``'s URDF to an unfinalised ``plant``, base welded, every joint of ``q`` actuated.

    Args:
        plant: a MultibodyPlant that is not finalized; the caller finalises it.
        robot: the arm, loaded from a URDF.
        collisions: keep the URDF's collision geometry.

    Returns:
        The arm's model instance.

    Raises:
        InputError: the Drake model lacks a joint of ``robot``.
    """
    text = urdf_for_drake(robot, collisions=collisions)
    parser = Parser(plant)
    _add_package_dirs(parser, robot.package_dirs)
    (instance,) = parser.AddModelsFromString(text, "urdf")
    base = root_link(text)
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
    return [plant.get_frame(FrameIndex(i)).name() for i in range(plant.num_frames())]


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
    def from_plant(cls, plant: MultibodyPlant, robot: RobotModel) -> JointMap:
        """The map of ``robot``'s joints in a finalized ``plant``, matched by name.

        Args:
            plant: a finalized MultibodyPlant with a joint of each name in ``robot.joint_names``,
                one position and one velocity each, and one actuator on each of them.
            robot: the Pinocchio model.

        Returns:
            The map.

        Raises:
            InputError: the plant is not finalized or does not match ``robot``.
        """
        if not plant.is_finalized():
            raise InputError("plant: expected a finalized MultibodyPlant, got one that is not finalized")
        nq, nv = plant.num_positions(), plant.num_velocities()
        names = robot.joint_names
        q_list: list[int] = []
        v_list: list[int] = []
        for name in names:
            if not plant.HasJointNamed(name):
                raise InputError(f"plant: expected a joint named {name!r} (a joint of mp.robot), found none")
            joint = plant.GetJointByName(name)
            if joint.num_positions() != 1 or joint.num_velocities() != 1:
                raise InputError(
                    f"plant: expected joint {name!r} with one position and one velocity, "
                    f"got {joint.num_positions()} and {joint.num_velocities()}"
                )
            q_list.append(joint.position_start())
            v_list.append(nq + joint.velocity_start())
        pin_of = {name: k for k, name in enumerate(names)}
        u_list: list[int] = []
        for a in plant.GetJointActuatorIndices():
            jname = plant.get_joint_actuator(a).joint().name()
            if jname not in pin_of:
                raise InputError(f"plant: expected actuators only on the joints of mp.robot, got one on {jname!r}")
            u_list.append(pin_of[jname])
        if sorted(u_list) != list(range(len(names))):
            missing = sorted(set(names) - {names[k] for k in u_list})
            raise InputError(f"plant: expected one actuator per joint of mp.robot, got none on {missing}")
        q_index, v_index, u_index = (np.array(a, dtype=int) for a in (q_list, v_list, u_list))
        m = len(names)
        identity = (
            nq == m
            and nv == m
            and np.array_equal(q_index, np.arange(m))
            and np.array_equal(v_index, m + np.arange(m))
            and np.array_equal(u_index, np.arange(m))
        )
        return cls(q_index, v_index, u_index, nq + nv, plant.num_actuated_dofs(), identity)
