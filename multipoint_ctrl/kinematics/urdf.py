"""What a URDF says about an arm before any library parses it: root link, joints, mimic joints, meshes.

Plain XML (the standard library's ``ElementTree``), shared by ``RobotModel`` (which joints it may
keep, which package folders resolve the meshes) and the Drake plant (root link, damping, the edits
Drake needs).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError

__all__ = [
    "UrdfJoint",
    "parse_urdf",
    "root_link",
    "joints",
    "mesh_uris",
    "resolve_mesh",
    "find_package_dirs",
]

#: URDF joint types with one degree of freedom (``continuous``: revolute without limits).
ONE_DOF = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True)
class UrdfJoint:
    """One ``<joint>`` of a URDF.

    Attributes:
        name: the joint's name.
        type: its URDF type ("revolute", "continuous", "prismatic", "fixed", "floating", "planar").
        mimic: the joint it mimics, or None.
        damping: ``<dynamics damping>`` [N m s/rad or N s/m], 0 where absent.
        friction: ``<dynamics friction>`` [N m or N], 0 where absent.
    """

    name: str
    type: str
    mimic: str | None
    damping: float
    friction: float


def parse_urdf(source: str | os.PathLike[str], *, text: bool = False) -> ET.Element:
    """The ``<robot>`` element of a URDF file (or of URDF text with ``text=True``).

    Raises:
        InputError: not XML, or XML whose root is not ``<robot>``.
    """
    what = "URDF text" if text else repr(str(source))
    try:
        root = ET.fromstring(str(source)) if text else ET.parse(os.fspath(source)).getroot()
    except (ET.ParseError, UnicodeDecodeError) as exc:
        raise InputError(f"path: expected a URDF file (XML with a <robot> root element), got {what}: {exc}") from None
    if root.tag != "robot":
        raise InputError(f"path: expected a URDF file (XML with a <robot> root element), got <{root.tag}> in {what}")
    return root


def root_link(root: ET.Element) -> str:
    """The root link: the one link that is no joint's child.

    Raises:
        InputError: the URDF has no root link or several.
    """
    links = [e.get("name", "") for e in root.findall("link")]
    children = {c.get("link") for c in root.findall("joint/child")}
    roots = [name for name in links if name not in children]
    if len(roots) != 1:
        raise InputError(f"robot.urdf_path: expected a URDF with exactly one root link, got {roots}")
    return roots[0]


def _float(element: ET.Element | None, attribute: str) -> float:
    if element is None:
        return 0.0
    try:
        return float(element.get(attribute, "0") or 0.0)
    except ValueError:
        return 0.0


def joints(root: ET.Element) -> dict[str, UrdfJoint]:
    """Every ``<joint>`` of the URDF by name, in file order."""
    out = {}
    for j in root.findall("joint"):
        mimic = j.find("mimic")
        dyn = j.find("dynamics")
        name = j.get("name", "")
        out[name] = UrdfJoint(
            name,
            j.get("type", ""),
            None if mimic is None else mimic.get("joint"),
            _float(dyn, "damping"),
            _float(dyn, "friction"),
        )
    return out


_DRAKE_NS = "{http://drake.mit.edu}"


def reflected_inertia(root: ET.Element) -> dict[str, float]:
    """Each joint's reflected rotor inertia [kg m^2]: ``rotor_inertia * gear_ratio^2`` of its transmission's actuator.

    Drake reads ``<drake:rotor_inertia>`` and ``<drake:gear_ratio>`` (default 1) and adds their product
    to the joint's diagonal entry of ``M(q)``; Pinocchio's ``model.armature`` is the same term.
    Joints without them are left out.
    """
    out: dict[str, float] = {}
    for tr in root.findall("transmission"):
        joint, actuator = tr.find("joint"), tr.find("actuator")
        if joint is None or actuator is None:
            continue
        rotor = actuator.find(_DRAKE_NS + "rotor_inertia")
        if rotor is None:
            continue
        gear = actuator.find(_DRAKE_NS + "gear_ratio")
        ratio = 1.0 if gear is None else _float(gear, "value")
        out[joint.get("name", "")] = _float(rotor, "value") * ratio**2
    return out


def mesh_uris(root: ET.Element) -> list[str]:
    """The ``filename`` of every ``<mesh>`` of the URDF (visual and collision)."""
    return [m.get("filename", "") for m in root.iter("mesh") if m.get("filename")]


def resolve_mesh(uri: str, urdf_dir: Path, package_dirs: Iterable[str | os.PathLike[str]]) -> Path | None:
    """The file a mesh URI names, or None where no package folder holds it.

    ``package://NAME/rest`` is ``DIR/NAME/rest`` for the first ``DIR`` of ``package_dirs`` that has it
    (Pinocchio's rule); ``file://`` and plain names are paths, relative to the URDF's folder.
    """
    if uri.startswith("package://"):
        rest = uri[len("package://") :]
        for d in package_dirs:
            candidate = Path(d) / rest
            if candidate.is_file():
                return candidate
        return None
    path = Path(uri[len("file://") :] if uri.startswith("file://") else uri)
    if not path.is_absolute():
        path = urdf_dir / path
    return path if path.is_file() else None


def find_package_dirs(urdf_path: Path, root: ET.Element, package_dirs: Iterable[str | os.PathLike[str]]) -> list[str]:
    """``package_dirs`` and, for each ``package://NAME`` they do not hold, the nearest folder above the URDF that does.

    A URDF inside its package tree (as in example-robot-data) then needs no ``package_dirs``.
    """
    dirs = [str(Path(d)) for d in package_dirs]
    names = {uri[len("package://") :].split("/", 1)[0] for uri in mesh_uris(root) if uri.startswith("package://")}
    for name in sorted(names):
        if any((Path(d) / name).is_dir() for d in dirs):
            continue
        for folder in urdf_path.resolve().parents:
            if (folder / name).is_dir():
                dirs.append(str(folder))
                break
    return dirs
