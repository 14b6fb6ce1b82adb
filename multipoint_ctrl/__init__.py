"""multipoint_ctrl: multi-point compliance control of redundant arms, the public API.

Set the compliance of the end-point and of virtual end-points on the links, get the joint
compliance (and stiffness) that achieves it as closely as the arm allows (multi-point compliance
control: concatenated Jacobian, maximum rank decomposition, weighted least squares, general
solution with a null-space term), and run it in a Drake simulation.

The library, imports one way: ``core`` (numpy and scipy) <- ``kinematics`` (Pinocchio, Coal) <-
``drake`` (the only package importing pydrake). The applications built on it (the paper's
experiments, demos, sweeps, reports, robot nodes and the ``multipoint-ctrl`` command) live in
``multipoint_ctrl.apps``, which nothing here imports. The names below that need Pinocchio are
loaded lazily, so that ``import multipoint_ctrl`` loads neither Pinocchio nor pydrake.
"""

from importlib import import_module as _import_module
from importlib import metadata as _metadata

from .core.points import CompliancePoint
from .core.solver import ComplianceSolution, ConstraintCase, solve_joint_compliance
from .errors import (
    DuplicateNameError,
    FrameNotFound,
    InputError,
    JointLimitError,
    MultipointCtrlError,
    NotFiniteError,
    NotPositiveDefiniteError,
    NotSymmetricError,
    SampledLoopWarning,
    ShapeError,
    SingularWeightError,
    TaskFrameError,
    UnknownOptionError,
    UnknownRobotError,
)

__version__ = _metadata.version("multipoint_ctrl")

_LAZY = {
    "Problem": ("core.problem", "Problem"),
    "RobotModel": ("kinematics.robot_model", "RobotModel"),
    "MultiPointCompliance": ("kinematics.multipoint", "MultiPointCompliance"),
    "ControllerConfig": ("control.config", "ControllerConfig"),
    "EnergyTank": ("control.tank", "EnergyTank"),
    "impedance_torque": ("control.law", "impedance_torque"),
    "modal_damping": ("control.law", "modal_damping"),
    "active_stiffness": ("kinematics.multipoint", "active_stiffness"),
    "robots": ("kinematics.robots", None),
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
    "JointLimitError",
    "TaskFrameError",
    "UnknownOptionError",
    "SampledLoopWarning",
    *_LAZY,
]


def __getattr__(name: str) -> object:
    if name in _LAZY:
        module, attr = _LAZY[name]
        mod = _import_module(f".{module}", __name__)
        value = mod if attr is None else getattr(mod, attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'multipoint_ctrl' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
