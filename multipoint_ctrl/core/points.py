"""CompliancePoint: the validated specification of one controlled point (numpy only).

A compliance point is the actual end-point or a virtual end-point on a link (the paper's "virtual
arm"): a point fixed on a robot frame at an offset, the task rows it controls, the task frame those
rows are expressed in, its desired compliance ``C*_i`` in that frame and its weight in eq. (11).
``MultiPointCompliance`` stacks the points' rows into ``J`` and their blocks into ``C*`` and ``W``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from ..errors import InputError
from . import validate as V

__all__ = ["CompliancePoint", "AXES", "AXIS_NAMES", "MAX_OFFSET", "parse_axes", "check_rotation"]

#: Rows of the 6-D twist (vx, vy, vz, wx, wy, wz) selected by each named ``axes`` value.
AXES: dict[str, tuple[int, ...]] = {
    "planar": (0, 1, 5),
    "spatial": (0, 1, 2, 3, 4, 5),
    "translation": (0, 1, 2),
    "rotation": (3, 4, 5),
}
AXIS_NAMES = ("x", "y", "z", "rx", "ry", "rz")
#: The largest distance [m] of a point from its frame. Arms reach 0.5-4 m (example-robot-data's
#: largest, the UR10, 1.3 m), so 100 m is beyond any point on or near an arm by more than an order
#: of magnitude; what it refuses is a unit slip (millimetres given as metres put a 0.1 m offset at
#: 100 m) or garbage (1e300 m overflows ``J`` and every product after it).
MAX_OFFSET = 100.0
_TASK_FRAMES = ("world", "local")


def parse_axes(axes: str | Iterable[Any]) -> tuple[int, ...]:
    """The twist rows of an ``axes`` value.

    A name of :data:`AXES` ("planar", "spatial", "translation", "rotation"), a row name of
    :data:`AXIS_NAMES` ("x", "y", "z", "rx", "ry", "rz"), or a sequence of distinct rows, each an
    index 0..5 into (vx, vy, vz, wx, wy, wz) or a row name. Booleans are no rows (``(True, False)``
    would read as y, x) and are refused.
    """
    expected = (
        f"a name ({', '.join(AXES)}) or distinct rows, each an index 0..5 or a name among {', '.join(AXIS_NAMES)}"
    )
    if isinstance(axes, str):
        if axes in AXES:
            return AXES[axes]
        if axes in AXIS_NAMES:
            return (AXIS_NAMES.index(axes),)
        raise InputError(f"axes: expected {expected}, got {axes!r}")
    try:
        items = list(axes)
    except TypeError:
        raise InputError(f"axes: expected {expected}, got {axes!r}") from None
    rows: list[int] = []
    for a in items:
        if isinstance(a, (bool, np.bool_)):
            raise InputError(f"axes: expected {expected}, got {axes!r}, which holds booleans (no row is a boolean)")
        if isinstance(a, (str, np.str_)) and str(a) in AXIS_NAMES:
            rows.append(AXIS_NAMES.index(str(a)))
        elif isinstance(a, (int, np.integer)) and 0 <= a <= 5:
            rows.append(int(a))
        elif isinstance(a, (float, np.floating)) and float(a).is_integer() and 0 <= a <= 5:
            rows.append(int(a))
        else:
            raise InputError(f"axes: expected {expected}, got {axes!r}")
    if not rows or len(set(rows)) != len(rows):
        raise InputError(f"axes: expected {expected}, got {axes!r}")
    return tuple(rows)


def check_rotation(R: npt.ArrayLike, name: str, atol: float = 1e-6) -> np.ndarray:
    """``R`` as a 3 x 3 rotation matrix (orthonormal, determinant +1)."""
    R = V.matrix(R, name, (3, 3))
    err = float(np.max(np.abs(R.T @ R - np.eye(3))))
    if err > atol or np.linalg.det(R) < 0:
        raise InputError(
            f"{name}: expected a rotation matrix (R^T R = I, det R = +1), got "
            f"max |R^T R - I| = {err:.3g}, det R = {np.linalg.det(R):.3g}"
        )
    return R


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False, init=False)
class CompliancePoint:
    """One controlled point: where it is, which rows it controls and how compliant it should be.

    Args:
        name: unique name of the point (e.g. "end", "v1").
        frame: name of the robot frame the point is fixed on (e.g. "link3", "tip").
        offset: position of the point in that frame ``p_FP`` [m], at most :data:`MAX_OFFSET` from it.
        axes: controlled rows: "planar" (vx, vy, wz), "spatial", "translation", "rotation", a row
            name, or a sequence of rows, each an index into (vx, vy, vz, wx, wy, wz) or a name of
            :data:`AXIS_NAMES` ("x", "y", "z", "rx", "ry", "rz"); booleans are refused.
        compliance: desired compliance ``C*_i`` in the task frame [m/N, rad/(N m)]: a vector (its
            diagonal, one entry per row, all positive) or a symmetric positive definite matrix.
        weight: weight in eq. (11): a positive scalar or one positive value per row.
        task_frame: the frame the rows are expressed in: "world", "local" (the point frame as it
            moves), a 3 x 3 rotation ``R_WT`` (columns: task axes in world coordinates), or a
            callable ``q -> R_WT``.

    The attributes hold the validated values: ``offset`` (3,), ``compliance`` (l x l) and ``weight``
    (l,) as read-only float arrays, a fixed ``task_frame`` rotation as a read-only 3 x 3 array.
    """

    name: str
    frame: str
    offset: np.ndarray
    axes: str | Sequence[int | str]
    compliance: np.ndarray
    weight: np.ndarray
    task_frame: str | np.ndarray | Callable[[np.ndarray], npt.ArrayLike]
    rows: tuple[int, ...] = field(init=False, repr=False)

    def __init__(
        self,
        name: str,
        frame: str,
        offset: npt.ArrayLike = (0.0, 0.0, 0.0),
        axes: str | Sequence[int | str] = "spatial",
        compliance: npt.ArrayLike | None = None,
        weight: npt.ArrayLike = 1.0,
        task_frame: str | npt.ArrayLike | Callable[[np.ndarray], npt.ArrayLike] = "world",
    ) -> None:
        if not isinstance(name, str) or not name:
            raise InputError(f"name: expected a non-empty string, got {name!r}")
        if not isinstance(frame, str) or not frame:
            raise InputError(f"frame: expected a frame name (non-empty string), got {frame!r}")
        set_ = object.__setattr__
        set_(self, "name", name)
        set_(self, "frame", frame)
        p_FP = V.vector(offset, "offset", 3)
        distance = math.hypot(*p_FP.tolist())  # no overflow on the way
        if not distance <= MAX_OFFSET:
            raise InputError(
                f"offset: expected a point within {MAX_OFFSET:g} m of its frame (MAX_OFFSET; no arm is larger), "
                f"got {p_FP.tolist()}, {distance:.3g} m away: offsets are in metres"
            )
        set_(self, "offset", _readonly(p_FP))
        set_(self, "axes", axes)
        rows = parse_axes(axes)
        set_(self, "rows", rows)
        l = len(rows)
        if compliance is None:
            raise InputError(f"compliance: expected {l} positive values or a {l} x {l} SPD matrix, got None")
        c = V.as_float_array(compliance, "compliance")
        if c.ndim == 1:
            c = V.vector(c, "compliance", l)
            if np.any(c <= 0):
                raise InputError(f"compliance: expected positive diagonal entries [m/N, rad/(N m)], got {c.tolist()}")
            c = np.diag(c)
        else:
            c = V.symmetric_psd(c, "compliance", l, definite=True)
        set_(self, "compliance", _readonly(c))
        w = V.as_float_array(weight, "weight")
        if w.ndim == 0:
            w = np.full(l, float(w))
        w = V.vector(w, "weight", l)
        if np.any(w <= 0):
            raise InputError(f"weight: expected positive values, got {w.tolist()}")
        set_(self, "weight", _readonly(w))
        if isinstance(task_frame, str):
            if task_frame not in _TASK_FRAMES:
                raise InputError(
                    "task_frame: expected 'world', 'local', a 3 x 3 rotation R_WT or a callable q -> R_WT, "
                    f"got {task_frame!r}"
                )
            set_(self, "task_frame", task_frame)
        elif callable(task_frame):
            set_(self, "task_frame", task_frame)
        else:
            set_(self, "task_frame", _readonly(check_rotation(task_frame, "task_frame")))

    @property
    def n_rows(self) -> int:
        """Number of task rows ``l_i`` this point controls."""
        return len(self.rows)

    @property
    def row_names(self) -> tuple[str, ...]:
        """Names of the controlled rows, in order (from "x", "y", "z", "rx", "ry", "rz")."""
        return tuple(AXIS_NAMES[r] for r in self.rows)

    def __repr__(self) -> str:
        c = self.compliance
        comp = np.diagonal(c).tolist() if V.is_diagonal(c) else c.tolist()
        tf = self.task_frame
        frame = tf if isinstance(tf, str) else ("callable" if callable(tf) else np.round(tf, 4).tolist())
        w = self.weight
        weight = float(w[0]) if np.all(w == w[0]) else w.tolist()
        return (
            f"CompliancePoint({self.name!r}, frame={self.frame!r}, offset={self.offset.tolist()}, "
            f"axes={'/'.join(self.row_names)}, compliance={comp}, weight={weight}, task_frame={frame})"
        )
