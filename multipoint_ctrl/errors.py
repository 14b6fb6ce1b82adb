"""Exception hierarchy of multipoint_ctrl.

Every error the toolkit raises for bad input is a :class:`MultipointCtrlError`, and also a
``ValueError`` (or ``KeyError`` for unknown names) so that callers who catch the built-in
exceptions keep working. Messages name the argument, what was expected and what came.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

__all__ = [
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
    "UnknownOptionError",
    "SampledLoopWarning",
    "JointLimitError",
    "TaskFrameError",
    "Notice",
    "JointDampingNotice",
    "ArmJointsNotice",
    "JointLimitNotice",
    "GravityEffortNotice",
    "PointRowsNotice",
    "GravityOffNotice",
    "LoadBucklingNotice",
]


def _rebuild(cls: type[BaseException], args: tuple[Any, ...], kwargs: dict[str, Any]) -> BaseException:
    """An error made again from the arguments it was made with (the pickle of :class:`MultipointCtrlError`)."""
    return cls(*args, **kwargs)


class MultipointCtrlError(Exception):
    """Base class of every error raised by multipoint_ctrl.

    An error made from structured arguments keeps them (``_init``), so that it pickles back into
    the same error: across a process pool or a Dask worker a user catches the clear error, not a
    ``TypeError`` from ``Exception``'s default, which passes only the message back to ``__init__``.
    """

    _init: tuple[tuple[Any, ...], dict[str, Any]] | None = None

    def __reduce__(self) -> Any:
        if self._init is None:
            return super().__reduce__()
        args, kwargs = self._init
        return (_rebuild, (type(self), args, kwargs), self.__dict__)


class InputError(MultipointCtrlError, ValueError):
    """An argument has a value outside what the function accepts."""


class ShapeError(InputError):
    """An array argument has the wrong shape.

    Args:
        name: the argument's name.
        expected: the expected shape, as text (e.g. ``"(6, 6)"``).
        got: the shape that came.
    """

    def __init__(self, name: str, expected: str, got: tuple[int, ...]) -> None:
        self._init = (name, expected, got), {}
        self.name, self.expected, self.got = name, expected, tuple(got)
        super().__init__(f"{name}: expected shape {expected}, got {self.got}")


class NotFiniteError(InputError):
    """An array argument holds NaN or infinite entries.

    Args:
        name: the argument's name.
        count: how many entries are NaN or infinite.
    """

    def __init__(self, name: str, count: int) -> None:
        self._init = (name, count), {}
        self.name, self.count = name, count
        super().__init__(f"{name}: expected finite values, got {count} NaN or infinite entries")


class NotSymmetricError(InputError):
    """A matrix that must be symmetric is not.

    Args:
        name: the argument's name.
        asymmetry: the largest entry of ``|A - A^T|``.
    """

    def __init__(self, name: str, asymmetry: float) -> None:
        self._init = (name, asymmetry), {}
        self.name, self.asymmetry = name, asymmetry
        super().__init__(f"{name}: expected a symmetric matrix, got max |A - A^T| = {asymmetry:.3g}")


class NotPositiveDefiniteError(InputError):
    """A matrix that must be positive (semi)definite is not.

    Args:
        name: the argument's name.
        expected: what was expected, as text (e.g. ``"a positive definite matrix"``).
        min_eigenvalue: the matrix's smallest eigenvalue.
    """

    def __init__(self, name: str, expected: str, min_eigenvalue: float) -> None:
        self._init = (name, expected, min_eigenvalue), {}
        self.name, self.min_eigenvalue = name, min_eigenvalue
        super().__init__(f"{name}: expected {expected}, got smallest eigenvalue {min_eigenvalue:.6g}")


class SingularWeightError(InputError):
    """The weighting matrix W of eq. (11) is singular.

    Args:
        name: the argument's name.
        detail: what makes it singular (e.g. its smallest eigenvalue).
    """

    def __init__(self, name: str, detail: str) -> None:
        self._init = (name, detail), {}
        self.name = name
        super().__init__(f"{name}: expected a nonsingular weighting matrix, got {detail}")


class FrameNotFound(MultipointCtrlError, KeyError):
    """A frame name is not in the robot model; the message lists the frames that do exist.

    Args:
        name: the frame name that came.
        frames: the model's frame names.
        argument: the name of the argument that held ``name``.
        expected: what was expected, as text; default "one of the model's frames".
    """

    def __init__(
        self, name: str, frames: Iterable[str], argument: str = "frame", *, expected: str | None = None
    ) -> None:
        frames = list(frames)
        self._init = (name, frames, argument), {"expected": expected}
        self.name, self.frames = name, list(frames)
        what = expected or "one of the model's frames"
        self.message = f"{argument}: expected {what}, got {name!r}; frames: {', '.join(self.frames)}"
        super().__init__(self.message)

    def __str__(self) -> str:  # KeyError would quote the message
        return self.message


class DuplicateNameError(InputError):
    """Two compliance points share a name."""


class UnknownRobotError(MultipointCtrlError, KeyError):
    """``robots.load`` was given a name it does not know.

    Args:
        name: the robot name that came.
        known: the names ``robots.load`` knows.
    """

    def __init__(self, name: str, known: Iterable[str]) -> None:
        known = list(known)
        self._init = (name, list(known)), {}
        self.name, self.known = name, list(known)
        self.message = f"name: expected one of {', '.join(self.known)}, got {name!r}"
        super().__init__(self.message)

    def __str__(self) -> str:
        return self.message


class UnknownOptionError(InputError, TypeError):
    """A keyword (or a mapping's key) that a function does not take; the message names the closest option.

    Also a ``TypeError``, which Python raises for an unexpected keyword argument.

    Args:
        message: the whole message.
        where: the function or mapping that was given it.
        name: the keyword that came.
        closest: the closest option, or None.
    """

    def __init__(self, message: str, where: str, name: str, closest: str | None) -> None:
        self._init = (message, where, name, closest), {}
        super().__init__(message)
        self.where, self.name, self.closest = where, name, closest


class SampledLoopWarning(UserWarning):
    """A sampled controller whose loop, linearised at its set-point, diverges at its period."""


class JointLimitError(InputError):
    """A configuration lies outside the arm's joint limits.

    Args:
        name: the argument's name (``"q_c"``, ``"q_equilibrium"``).
        violations: ``(joint, "lower" or "upper", limit, value)`` of each joint outside its limits.
    """

    def __init__(self, name: str, violations: Iterable[tuple[str, str, float, float]]) -> None:
        violations = list(violations)
        self._init = (name, violations), {}
        self.name, self.violations = name, list(violations)
        parts = [f"{j!r} = {v:.6g} beyond its {side} limit {lim:.6g}" for j, side, lim, v in self.violations]
        super().__init__(
            f"{name}: expected joint positions within the URDF's limits [rad or m], got {'; '.join(parts)}"
        )


class TaskFrameError(InputError):
    """A compliance point's ``task_frame`` callable raised or gave no rotation at a configuration."""


# ---------------------------------------------------------------------------------------------- notices
# What multipoint_ctrl tells a user about an input it accepts but that may not do what they expect.
# Logged once per cause (multipoint_ctrl.notices); raised as these classes inside notices.raising().


class Notice(MultipointCtrlError):
    """A notice, raised as an error inside :func:`multipoint_ctrl.notices.raising` (else logged once)."""


class JointDampingNotice(Notice):
    """The URDF's joint damping (or friction) was left out of the Drake plant."""


class ArmJointsNotice(Notice):
    """``RobotModel.from_urdf`` took a gripper, finger or wheel joint as a joint of the arm."""


class JointLimitNotice(Notice):
    """A configuration (an initial ``q0``) lies outside the arm's joint limits."""


class GravityEffortNotice(Notice):
    """Holding the arm against gravity at a configuration needs more torque than the URDF's effort limits."""


class PointRowsNotice(Notice):
    """A compliance point has rows that the joints before it cannot move independently at any configuration."""


class GravityOffNotice(Notice):
    """A simulated arm that gravity loads, run without gravity compensation: it sags."""


class LoadBucklingNotice(Notice):
    """The load-corrected joint stiffness was not positive definite: the closest one that is was used."""
