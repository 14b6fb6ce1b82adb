"""The arms that come with multipoint_ctrl: the paper's planar arms and the Franka Panda.

``load("planar_6link")`` and ``load("planar_7link")`` read the URDFs bundled in ``urdf/`` (Table 1
of the paper); ``load("panda")`` reads the Panda of example-robot-data with its two finger joints
locked (7 joints).
"""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import InputError, UnknownRobotError
from .robot_model import RobotModel

__all__ = ["load", "urdf_path", "urdf_dir", "example_robot_data_root", "NAMES", "PANDA_Q_READY"]

NAMES = ("planar_6link", "planar_7link", "panda")

#: The Panda's "ready" pose (joints 1..7) [rad], away from joint limits and singularities.
PANDA_Q_READY = np.array([0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398])
PANDA_FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")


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
        raise InputError("name: 'panda' needs the example-robot-data package (pip install example-robot-data)") from exc
    return Path(str(dist.locate_file("cmeel.prefix/share")))


def urdf_path(name: str) -> Path:
    """The URDF file of a known robot."""
    if name in ("planar_6link", "planar_7link"):
        return urdf_dir() / f"{name}.urdf"
    if name == "panda":
        return example_robot_data_root() / "example-robot-data/robots/panda_description/urdf/panda.urdf"
    raise UnknownRobotError(name, NAMES)


def load(name: str) -> RobotModel:
    """A :class:`RobotModel` of a known arm: "planar_6link", "planar_7link" or "panda"."""
    path = urdf_path(name)
    if name != "panda":
        return RobotModel.from_urdf(path, name=name)
    root = example_robot_data_root()
    full = pin.buildModelFromUrdf(str(path))
    lock = [full.getJointId(j) for j in PANDA_FINGER_JOINTS]
    reduced = pin.buildReducedModel(full, lock, pin.neutral(full))
    return RobotModel(reduced, "panda", urdf_path=path, package_dirs=[root], locked_joints=PANDA_FINGER_JOINTS)
