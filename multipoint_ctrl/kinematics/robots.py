"""The arms that come with multipoint_ctrl: the paper's planar arms and serial arms of example-robot-data.

``load("planar_6link")`` and ``load("planar_7link")`` read the URDFs bundled in ``urdf/`` (Table 1
of the paper); ``load("iiwa14")`` (also ``"iiwa"``) reads Drake's own KUKA iiwa 14 URDF, bundled in
``urdf/drake_models/`` with its licence (``package://drake_models/...`` in Drake); ``load("fr3")``
the Franka Research 3 (franka_description's URDF with its hand, Apache-2.0: ``urdf/fr3/NOTICE``).
The others read a URDF of example-robot-data through ``RobotModel.from_urdf`` with the joints that are the arm
(:data:`ARMS`): every other joint (fingers, grippers, torso, head, wheels) is locked at 0.
"""

from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError, UnknownRobotError
from .robot_model import RobotModel

__all__ = [
    "load",
    "urdf_path",
    "urdf_dir",
    "example_robot_data_root",
    "Arm",
    "ARMS",
    "NAMES",
    "ALIASES",
    "PANDA_Q_READY",
    "DRAKE_MODELS",
]

#: The folder of ``urdf/`` that holds the files of Drake's ``drake_models`` package this project bundles.
DRAKE_MODELS = "drake_models"


@dataclass(frozen=True)
class Arm:
    """A known arm.

    Attributes:
        urdf: the URDF: a bundled file name, or a path inside example-robot-data's ``robots/``.
        joints: the arm's joints (the others are locked); None: every moving joint.
        end_frame: the frame of its end-effector (a link of the URDF).
        q_home: a configuration away from joint limits and singularities [rad].
    """

    urdf: str
    joints: tuple[str, ...] | None
    end_frame: str
    q_home: tuple[float, ...]

    @property
    def bundled(self) -> bool:
        """True for the URDFs that ship with multipoint_ctrl (``urdf/``, Drake's models included)."""
        return "/" not in self.urdf or self.urdf.startswith(DRAKE_MODELS + "/")


def _names(prefix: str, n: int, suffix: str = "_joint", start: int = 1) -> tuple[str, ...]:
    return tuple(f"{prefix}{k}{suffix}" for k in range(start, start + n))


_UR_HOME = (0.3, -1.2, 1.4, -1.6, -1.4, 0.4)

#: The known arms by name. On robots with more than an arm: the Panda without its fingers; Talos'
#: left arm from ``arm_left_2_joint`` to ``arm_left_7_joint`` (the file's root is ``arm_left_1_link``;
#: the gripper is locked); TIAGo's seven arm joints, with torso, head and wheels locked.
ARMS: dict[str, Arm] = {
    "planar_6link": Arm("planar_6link.urdf", None, "tip", (1.2, -0.8, 1.4, -0.6, -1.2, -1.0)),
    "planar_7link": Arm("planar_7link.urdf", None, "tip", (0.6, 0.4, 0.3, 0.5, -0.4, 0.6, 0.3)),
    "panda": Arm(
        "panda_description/urdf/panda.urdf",
        _names("panda_joint", 7, ""),
        "panda_hand_tcp",
        (0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398),
    ),
    # Drake's iiwa 14 (drake_models at the commit Drake 1.51 pins); q_home bends the elbow away from
    # the straight arm's singularity.
    "iiwa14": Arm(
        f"{DRAKE_MODELS}/iiwa_description/urdf/iiwa14_no_collision.urdf",
        None,
        "iiwa_link_7",
        (0.0, 0.6, 0.0, -1.6, 0.0, 0.9, 0.0),
    ),
    "ur3": Arm("ur_description/urdf/ur3_robot.urdf", None, "tool0", _UR_HOME),
    "ur5": Arm("ur_description/urdf/ur5_robot.urdf", None, "tool0", _UR_HOME),
    "ur10": Arm("ur_description/urdf/ur10_robot.urdf", None, "tool0", _UR_HOME),
    "xarm7": Arm("xarm_description/urdf/xarm7.urdf", None, "link_eef", (0.2, 0.3, -0.2, 1.2, 0.3, 0.9, 0.1)),
    "kinova": Arm(
        "kinova_description/robots/kinova.urdf",
        _names("j2s6s200_joint_", 6, ""),
        "j2s6s200_end_effector",
        (0.3, 2.9, 1.3, -2.1, 1.4, 0.2),
    ),
    "talos_left_arm": Arm(
        "talos_data/robots/talos_left_arm.urdf",
        _names("arm_left_", 6, start=2),
        "gripper_left_base_link",
        (0.4, 0.3, -1.2, 0.3, 0.4, -0.2),
    ),
    "tiago_arm": Arm(
        "tiago_description/robots/tiago_no_hand.urdf",
        _names("arm_", 7),
        "arm_tool_link",
        (0.7, 0.3, -1.2, 1.6, 0.4, 0.5, 0.3),
    ),
    # franka_description's frame names (fr3_link0..8, fr3_hand, fr3_hand_tcp); the fingers locked closed
    "fr3": Arm(
        "fr3.urdf",
        _names("fr3_joint", 7, ""),
        "fr3_hand_tcp",
        (0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398),
    ),
}
NAMES = tuple(ARMS)
#: Other names :func:`load` and :func:`urdf_path` take.
ALIASES: dict[str, str] = {"iiwa": "iiwa14"}

#: The Panda's "ready" pose (joints 1..7) [rad], away from joint limits and singularities.
PANDA_Q_READY = np.array(ARMS["panda"].q_home)
PANDA_FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
#: The FR3's "ready" pose (joints 1..7) [rad], as the Panda's.
FR3_Q_READY = np.array(ARMS["fr3"].q_home)


def urdf_dir() -> Path:
    """The folder of the bundled URDFs (inside the package once installed, ``urdf/`` in a checkout)."""
    here = Path(__file__).resolve().parent
    for candidate in (here.parent / "urdf", here.parent.parent / "urdf"):
        if (candidate / "planar_6link.urdf").is_file():
            return candidate
    raise FileNotFoundError(f"bundled URDFs not found next to {here}")


def example_robot_data_root() -> Path:
    """The package folder of example-robot-data (``.../share``, holding ``example-robot-data/``)."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:
        raise InputError(
            "name: this arm needs the example-robot-data package (pip install example-robot-data)"
        ) from exc
    return Path(str(dist.locate_file("cmeel.prefix/share")))


def _arm(name: str) -> Arm:
    name = ALIASES.get(name, name) if isinstance(name, str) else name
    if not isinstance(name, str) or name not in ARMS:
        raise UnknownRobotError(str(name), NAMES)
    return ARMS[name]


def urdf_path(name: str) -> Path:
    """The URDF file of a known robot."""
    arm = _arm(name)
    if arm.bundled:
        return urdf_dir() / arm.urdf
    return example_robot_data_root() / "example-robot-data/robots" / arm.urdf


def load(name: str) -> RobotModel:
    """A :class:`RobotModel` of a known arm (:data:`NAMES`), its non-arm joints locked."""
    arm = _arm(name)
    path = urdf_path(name)
    dirs = [] if arm.bundled else [example_robot_data_root()]
    return RobotModel.from_urdf(path, package_dirs=dirs, name=ALIASES.get(name, name), joints=arm.joints)
