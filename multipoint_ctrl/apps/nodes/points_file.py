"""Compliance points from a TOML or YAML file: the arm, its equilibrium and its points, for the LCM node.

A points file describes what ``multipoint-ctrl lcm panda --points FILE`` controls (see
``examples/panda_points.toml``)::

    robot = "panda"              # a name robots.load knows (default "panda")
    q_equilibrium = [...]        # [rad], optional: default the pose the robot is in when the node starts
    null_compliance = 0.1        # [rad/(N m)], optional
    singular_band = [0.05, 0.15] # optional: the continuous solver's band of W J's singular values
    damping = 2.0                # B_j [N m s/rad], optional (or damping_ratio, torque_limit)

    [controller]                 # optional: any option of ControllerConfig (gains, damping,
    energy_tank = 2.0            # damping_ratio, torque_limit, torque_rate_limit, energy_tank, ...)

    [[points]]
    name = "hand"
    frame = "panda_hand"         # a frame of the robot's URDF
    offset = [0.0, 0.0, 0.1]     # p_FP [m], in that frame
    axes = "spatial"             # "spatial", "translation", "rotation", "planar" or a list of rows
    compliance = [0.002, 0.002, 0.002, 0.05, 0.05, 0.05]   # [m/N, rad/(N m)], one per row, or a matrix
    weight = 1.0                 # a scalar or one per row
    task_frame = "world"         # "world", "local" or a 3 x 3 rotation R_WT (rows of the matrix)

    [contact]                    # optional: a compliance point at a measured contact (ContactPoints)
    normal_compliance = 0.002    # [m/N] along the surface normal; any field of ContactPoints
    tangent_compliance = 0.001   # (weight, contact_force, torque_noise, collision_urdf, links, ...)

A ``[contact]`` table runs the momentum observer and the contact localizer in each tick of the node,
on the robot's measured joint torque; it needs ``gains = "measured"`` and an energy tank in the
controller's options (the point's gains change only through the tank).

Rows in ``axes`` lists are indices 0..5 into (vx, vy, vz, wx, wy, wz) or the names
``x, y, z, rx, ry, rz``. Unknown keys are errors (a typo on a robot is not a default); a misspelt
controller option names the closest one. The controller's options (``damping``, ``damping_ratio``
and ``torque_limit`` at the top, or any :class:`~multipoint_ctrl.control.config.ControllerConfig`
field in the ``[controller]`` table, not both for one option) load into a ControllerConfig; the
options the file does not give are the node's (:meth:`PointsFile.controller_config`).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from ...control.config import ControllerConfig
from ...core.continuous import ContinuousSolver
from ...core.points import AXIS_NAMES, CompliancePoint
from ...errors import InputError
from ...kinematics import robots
from ...kinematics.contact_points import ContactPoints
from ...kinematics.multipoint import MultiPointCompliance

__all__ = ["PointsFile", "load_points_file", "parse_points"]

#: the controller's options a file may give at its top level (any other goes in its [controller] table)
_TOP_CONTROLLER_KEYS = ("damping", "damping_ratio", "torque_limit")
_TOP_KEYS = (
    "robot",
    "q_equilibrium",
    "null_compliance",
    "singular_band",
    *_TOP_CONTROLLER_KEYS,
    "controller",
    "points",
    "contact",
)
#: the period the file's controller options are checked with (the node's 1 kHz loop; energy_tank needs one)
_CHECK_PERIOD = 1e-3
_POINT_KEYS = ("name", "frame", "offset", "axes", "compliance", "weight", "task_frame")


@dataclass(frozen=True)
class PointsFile:
    """What a points file says.

    Attributes:
        path: where it was read from (None for a dict).
        robot: the arm's name (:func:`multipoint_ctrl.robots.load`).
        points: the compliance points.
        q_equilibrium: ``q_c`` [rad], or None (the node takes the pose at start).
        null_compliance: the null-space compliance [rad/(N m)], or None (the default).
        contact: the ``[contact]`` table's :class:`ContactPoints`, or None.
        singular_band: ``(s_lo, s_hi)`` of :class:`~multipoint_ctrl.core.continuous.ContinuousSolver`
            (a direction where ``W J`` is nearly singular takes the self-motion's compliance, not the
            near-infinite one of the exact solution), or None: the exact solver.
        controller: the controller options the file gives, ``{ControllerConfig field: value}``
            (checked when the file is read).
    """

    path: Path | None
    robot: str
    points: tuple[CompliancePoint, ...]
    q_equilibrium: np.ndarray | None = None
    null_compliance: float | None = None
    controller: dict[str, Any] = field(default_factory=dict)
    contact: ContactPoints | None = None
    singular_band: tuple[float, float] | None = None

    def controller_config(self, base: ControllerConfig | None = None) -> ControllerConfig:
        """The file's controller options over ``base`` (default ``ControllerConfig()``; a node passes its own).

        Raises:
            InputError: an option that is not valid, or ``load = "port"``: the nodes a points file runs
                have no wrench source (``"estimated"`` reads the robot's external torque).
        """
        source = f"{self.path or 'points file'}: controller"
        config = ControllerConfig.from_mapping(self.controller, base=base, source=source)
        if config.load == "port":
            raise InputError(
                f"{source}: load: expected None or 'estimated' (a points file's node has no wrench source for "
                "'port'; build lcm_controller_diagram yourself and connect its point_wrenches input), got 'port'"
            )
        return config

    def compliance(self) -> MultiPointCompliance:
        """The arm (loaded) with these points.

        Raises:
            JointLimitError: ``q_equilibrium`` lies outside the arm's joint limits.
        """
        robot = robots.load(self.robot)
        if self.q_equilibrium is not None:
            name = f"{self.path or 'points file'}: q_equilibrium"
            robot.check_within_limits(self.q_equilibrium, name)
            robot.notice_gravity_beyond_effort(self.q_equilibrium, name)
        points: list[Any] = [*self.points, *([] if self.contact is None else [self.contact])]
        kw: dict[str, Any] = {}
        if self.null_compliance is not None:
            kw["null_compliance"] = self.null_compliance
        if self.singular_band is not None:
            kw["solver"] = ContinuousSolver(self.singular_band)
        return MultiPointCompliance(robot, points, **kw)


def _where(source: str, key: str) -> str:
    return f"{source}: {key}"


def _axes(value: Any, where: str) -> str | list[int]:
    if isinstance(value, str):
        return value
    if not isinstance(value, list) or not value:
        raise InputError(f"{where}: expected a name or a list of rows, got {value!r}")
    rows: list[int] = []
    for a in value:
        if isinstance(a, str):
            if a not in AXIS_NAMES:
                raise InputError(f"{where}: expected row names among {', '.join(AXIS_NAMES)}, got {a!r}")
            rows.append(AXIS_NAMES.index(a))
        elif isinstance(a, int) and not isinstance(a, bool):
            rows.append(a)
        else:
            raise InputError(f"{where}: expected row indices 0..5 or names, got {a!r}")
    return rows


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(f"{where}: expected a finite number, got {value!r}")
    return float(value)


def _point(entry: Any, k: int, source: str) -> CompliancePoint:
    where = f"{source}: points[{k}]"
    if not isinstance(entry, dict):
        raise InputError(f"{where}: expected a table of {', '.join(_POINT_KEYS)}, got {entry!r}")
    unknown = sorted(set(entry) - set(_POINT_KEYS))
    if unknown:
        raise InputError(f"{where}: expected keys among {', '.join(_POINT_KEYS)}, got {', '.join(unknown)}")
    for key in ("name", "frame", "compliance"):
        if key not in entry:
            raise InputError(f"{where}: expected a {key!r}, got none")
    kw: dict[str, Any] = {"name": entry["name"], "frame": entry["frame"], "compliance": entry["compliance"]}
    if "offset" in entry:
        kw["offset"] = entry["offset"]
    if "axes" in entry:
        kw["axes"] = _axes(entry["axes"], f"{where}.axes")
    if "weight" in entry:
        kw["weight"] = entry["weight"]
    if "task_frame" in entry:
        kw["task_frame"] = entry["task_frame"]
    try:
        return CompliancePoint(**kw)
    except InputError as exc:
        raise InputError(f"{where} ({entry['name']!r}): {exc}") from None


def parse_points(data: Any, source: str = "points file", path: Path | None = None) -> PointsFile:
    """A :class:`PointsFile` from the parsed contents of a file (a dict).

    Args:
        data: the file's contents, as TOML or YAML parse them.
        source: how errors name the file.
        path: the file, if any.

    Raises:
        InputError: a key that is unknown or missing, a value that is not what is expected.
    """
    if not isinstance(data, dict):
        raise InputError(f"{source}: expected a table with a 'points' list, got {type(data).__name__}")
    unknown = sorted(set(data) - set(_TOP_KEYS))
    if unknown:
        raise InputError(f"{source}: expected keys among {', '.join(_TOP_KEYS)}, got {', '.join(unknown)}")
    robot = data.get("robot", "panda")
    if not isinstance(robot, str) or (robot not in robots.NAMES and robot not in robots.ALIASES):
        raise InputError(f"{_where(source, 'robot')}: expected one of {', '.join(robots.NAMES)}, got {robot!r}")
    entries = data.get("points")
    if not isinstance(entries, list) or not entries:
        raise InputError(f"{_where(source, 'points')}: expected a non-empty list of points, got {entries!r}")
    points = tuple(_point(e, k, source) for k, e in enumerate(entries))
    q_c = None
    if "q_equilibrium" in data:
        q = data["q_equilibrium"]
        if not isinstance(q, list):
            raise InputError(f"{_where(source, 'q_equilibrium')}: expected a list of joint angles [rad], got {q!r}")
        q_c = np.array([_number(x, _where(source, "q_equilibrium")) for x in q])
    null = (
        None if "null_compliance" not in data else _number(data["null_compliance"], _where(source, "null_compliance"))
    )
    controller: dict[str, Any] = {k: data[k] for k in _TOP_CONTROLLER_KEYS if k in data}
    section = data.get("controller", {})
    if not isinstance(section, dict):
        raise InputError(f"{_where(source, 'controller')}: expected a table of controller options, got {section!r}")
    twice = sorted(set(section) & set(controller))
    if twice:
        raise InputError(
            f"{_where(source, 'controller')}: expected each option once, got {', '.join(twice)} at the top and "
            "in the [controller] table"
        )
    controller.update(section)
    # checked now (names and values), so that a bad option fails when the file is read
    ControllerConfig.from_mapping(
        controller, base=ControllerConfig(period=_CHECK_PERIOD), source=_where(source, "controller")
    )
    contact = None if "contact" not in data else _contact(data["contact"], _where(source, "contact"))
    band = None if "singular_band" not in data else _band(data["singular_band"], _where(source, "singular_band"))
    return PointsFile(path, robot, points, q_c, null, controller, contact, band)


def _band(value: Any, where: str) -> tuple[float, float]:
    """``singular_band``: two numbers ``[s_lo, s_hi]``, ``0 <= s_lo < s_hi``."""
    if not isinstance(value, list) or len(value) != 2:
        raise InputError(f"{where}: expected two numbers [s_lo, s_hi] with 0 <= s_lo < s_hi, got {value!r}")
    lo, hi = (_number(x, where) for x in value)
    try:
        return ContinuousSolver((lo, hi)).band
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None


def _contact(entry: Any, where: str) -> ContactPoints:
    """The ``[contact]`` table as :class:`ContactPoints` (its fields by name)."""
    names = [f.name for f in fields(ContactPoints)]
    if not isinstance(entry, dict):
        raise InputError(f"{where}: expected a table of {', '.join(names)}, got {entry!r}")
    unknown = sorted(set(entry) - set(names))
    if unknown:
        raise InputError(f"{where}: expected keys among {', '.join(names)}, got {', '.join(unknown)}")
    kw = dict(entry)
    for key in ("reference", "links"):
        if isinstance(kw.get(key), list):
            kw[key] = tuple(kw[key])
    try:
        return ContactPoints(**kw)
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None


def load_points_file(path: str | Path) -> PointsFile:
    """Read a points file: TOML (``.toml``) or YAML (``.yaml``, ``.yml``).

    Raises:
        InputError: the file cannot be read or parsed, or says something that is not a valid spec.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".toml", ".yaml", ".yml"):
        raise InputError(f"points file: expected a .toml, .yaml or .yml file, got {str(path)!r}")
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputError(f"points file: expected a readable file, got {str(path)!r} ({exc.strerror})") from None
    try:
        if suffix == ".toml":
            data: Any = tomllib.loads(text)
        else:
            import yaml  # type: ignore[import-untyped]

            data = yaml.safe_load(text)
    except Exception as exc:  # the parsers' own errors (line and column)
        raise InputError(f"{path}: expected valid {suffix[1:].upper()}, got an error: {exc}") from None
    return parse_points(data, str(path), path)
