"""Drake's own models that multipoint_ctrl bundles, and the package map entry that finds them offline.

Drake's wheels carry no robot models: ``package://drake_models/...`` names files of
RobotLocomotion/models that Drake downloads on first use (into ``~/.cache/drake/package_map``), and
fails to find without a network. multipoint_ctrl bundles the few it uses, from the commit that
Drake 1.51 pins (``pydrake/share/drake/multibody/parsing/drake_models.json``), with their licences,
in ``urdf/drake_models/`` (see its README.md): the KUKA iiwa 14 without collision geometry
(:data:`IIWA14_URL`, the arm of ``robots.load("iiwa14")``) and the Schunk WSG 50 gripper with its
fingertips (:data:`WSG_URL`), each with its visual meshes.

:func:`use_bundled_drake_models` points a parser's ``drake_models`` at that copy; it is what
``MakeHardwareStation(scenario, parser_preload_callback=use_bundled_drake_models)`` needs to build
a station offline. The copy holds only :data:`BUNDLED_URLS`: :func:`missing_from_bundle` says which
of a scenario's ``drake_models`` files it lacks (those need Drake's download).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from pydrake.multibody.parsing import PackageMap, Parser

from ..errors import InputError
from ..kinematics.robots import DRAKE_MODELS, urdf_dir

__all__ = [
    "DRAKE_MODELS_PACKAGE",
    "IIWA14_URL",
    "WSG_URL",
    "BUNDLED_URLS",
    "drake_models_dir",
    "use_bundled_drake_models",
    "missing_from_bundle",
]

#: The package name Drake's URLs use.
DRAKE_MODELS_PACKAGE = "drake_models"
#: Drake's iiwa 14, visual meshes only (the model of ``robots.load("iiwa14")``).
IIWA14_URL = "package://drake_models/iiwa_description/urdf/iiwa14_no_collision.urdf"
#: The Schunk WSG 50 with fingertips (box and sphere collision geometry, visual meshes).
WSG_URL = "package://drake_models/wsg_50_description/sdf/schunk_wsg_50_with_tip.sdf"
#: The model files of ``drake_models`` that the bundled copy holds.
BUNDLED_URLS = (IIWA14_URL, WSG_URL)


def drake_models_dir() -> Path:
    """The bundled copy of ``drake_models`` (a folder with its ``package.xml``)."""
    return urdf_dir() / DRAKE_MODELS


def use_bundled_drake_models(parser: Parser | PackageMap) -> None:
    """Make ``package://drake_models/...`` resolve to the bundled copy, with no download.

    It replaces Drake's default entry (a remote archive, downloaded on first use): a file the copy
    does not hold (anything but :data:`BUNDLED_URLS` and their meshes) is then not found, even
    online. Usable as ``MakeHardwareStation``'s ``parser_preload_callback``; manipulation copies
    the entry into the plants its drivers build.

    Args:
        parser: a Parser, or a PackageMap.

    Raises:
        InputError: neither a Parser nor a PackageMap.
    """
    if isinstance(parser, Parser):
        package_map = parser.package_map()
    elif isinstance(parser, PackageMap):
        package_map = parser
    else:
        raise InputError(f"parser: expected a pydrake Parser or PackageMap, got {type(parser).__name__}")
    if package_map.Contains(DRAKE_MODELS_PACKAGE):
        package_map.Remove(DRAKE_MODELS_PACKAGE)
    package_map.Add(DRAKE_MODELS_PACKAGE, drake_models_dir())


def missing_from_bundle(urls: Iterable[str]) -> list[str]:
    """The ``package://drake_models/`` URLs among ``urls`` whose file the bundled copy lacks."""
    root = drake_models_dir()
    prefix = f"package://{DRAKE_MODELS_PACKAGE}/"
    return [u for u in urls if u.startswith(prefix) and not (root / u[len(prefix) :]).is_file()]
