"""multipoint_ctrl: multi-point compliance control of redundant arms, the public API.

Set the compliance of the end-point and of virtual end-points on the links, get the joint
compliance (and stiffness) that achieves it as closely as the arm allows (multi-point compliance
control: concatenated Jacobian, maximum rank decomposition, weighted least squares, general
solution with a null-space term), and run it in a Drake simulation.

Layers, imports one way: ``core`` (numpy and scipy) <- ``kinematics`` (Pinocchio, Coal) <- ``drake``
(the only package importing pydrake); ``experiments``, ``plotting`` and ``cli`` on top. The names
below that need Pinocchio are loaded lazily, so that ``import multipoint_ctrl`` loads neither
Pinocchio nor pydrake.
"""

from __future__ import annotations

import importlib.metadata
from typing import Any

from .core.points import CompliancePoint
from .core.solver import ComplianceSolution, ConstraintCase, solve_joint_compliance
from .errors import (
    DuplicateNameError,
    FrameNotFound,
    InputError,
    MultipointCtrlError,
    NotFiniteError,
    NotPositiveDefiniteError,
    NotSymmetricError,
    ShapeError,
    SingularWeightError,
    UnknownRobotError,
)

__version__ = importlib.metadata.version("multipoint_ctrl")

_LAZY = {
    "Problem": ("core.problem", "Problem"),
    "RobotModel": ("kinematics.robot_model", "RobotModel"),
    "MultiPointCompliance": ("kinematics.multipoint", "MultiPointCompliance"),
    "impedance_torque": ("core.law", "impedance_torque"),
    "modal_damping": ("core.law", "modal_damping"),
    "active_stiffness": ("kinematics.multipoint", "active_stiffness"),
    "robots": ("kinematics.robots", None),
    "experiments": ("experiments", None),
    "plotting": ("plotting", None),
    "ObstaclePoints": ("kinematics.obstacle_points", "ObstaclePoints"),
    "PointSource": ("kinematics.sources", "PointSource"),
    "StaticPoints": ("kinematics.sources", "StaticPoints"),
    "ContinuousSolver": ("core.continuous", "ContinuousSolver"),
    "solve_continuous": ("core.continuous", "solve_continuous"),
    "MomentumObserver": ("kinematics.momentum_observer", "MomentumObserver"),
    "ContactLocalizer": ("kinematics.contact_localizer", "ContactLocalizer"),
    "ContactEstimate": ("kinematics.contact_estimate", "ContactEstimate"),
    "ContactStatus": ("kinematics.contact_estimate", "ContactStatus"),
    "ContactPoints": ("kinematics.contact_points", "ContactPoints"),
}

__all__ = [
    "solve_joint_compliance",
    "ComplianceSolution",
    "ConstraintCase",
    "CompliancePoint",
    "MultipointCtrlError",
    "InputError",
    "ShapeError",
    "NotFiniteError",
    "NotSymmetricError",
    "NotPositiveDefiniteError",
    "SingularWeightError",
    "FrameNotFound",
    "DuplicateNameError",
    "UnknownRobotError",
    *_LAZY,
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        module, attr = _LAZY[name]
        mod = importlib.import_module(f".{module}", __name__)
        value = mod if attr is None else getattr(mod, attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'multipoint_ctrl' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
