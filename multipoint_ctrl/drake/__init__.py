"""The Drake layer: the controller as a LeafSystem, the arm's plant, disturbances, simulation and results.

The only package of multipoint_ctrl that imports pydrake.

- :class:`MultiPointComplianceController`: eq. (19) on Drake ports (``controller``): continuous or
  sampled, with limits, an energy tank and a ``status`` output (:data:`STATUS_FIELDS`).
- :func:`add_arm_plant`, :func:`urdf_for_drake`, :func:`drake_frame`, :class:`JointMap`: the arm as a
  MultibodyPlant from the same URDF as its Pinocchio model (``plant``).
- :class:`Disturbance` with a :class:`Step`, :class:`Pulse` or callable profile, and the
  :class:`DisturbanceSource` that applies it (``disturbance``).
- :func:`build_diagram`, :func:`simulate` (``simulation``), returning a :class:`SimulationResult`
  (``results``) whose point displacements come from a :class:`PointObserver` (``observer``), that
  is from Drake's kinematics.
- :func:`register_obstacles` (``obstacles``) and :func:`write_animation_html` (``animation``).
- :func:`lcm_controller_diagram` and :class:`PandaLcmNode` (``lcm``): the controller as an LCM node
  for a Franka Panda on drake-franka-driver; :func:`simulated_panda_station` (``lcm_station``), the
  simulated robot on the other end of the bus.

``active_stiffness`` (Salisbury's baseline: the end-point alone) lives in
:mod:`multipoint_ctrl.kinematics.multipoint` (also ``multipoint_ctrl.active_stiffness``); it is
re-exported here for code that imports it from ``multipoint_ctrl.drake``.

Typing: pydrake's generated stubs type arrays as ``numpy.ndarray[numpy.float64[m, 1]]``, which no
numpy array type matches, and port values and calc callbacks as ``object``; values that cross into
pydrake are annotated ``Any`` where mypy would otherwise reject them.
"""

from __future__ import annotations

from importlib import import_module as _import_module
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..kinematics.multipoint import active_stiffness
    from .animation import write_animation_html
    from .controller import DEFAULT_DAMPING, GAINS, STATUS_FIELDS, MultiPointComplianceController
    from .disturbance import Disturbance, DisturbanceSource, Pulse, Step
    from .lcm import LINK_STATUS_FIELDS, PandaCommandGate, PandaLcmNode, lcm_controller_diagram
    from .lcm_station import PandaStation, run_with_station, simulated_panda_station
    from .observer import PointObserver
    from .obstacles import register_obstacles
    from .plant import JointMap, add_arm_plant, drake_frame, urdf_for_drake
    from .results import SimulationResult
    from .simulation import ArmDiagram, build_diagram, simulate

#: Each public name and the module it lives in: loaded on first use, so that importing one piece
#: (``multipoint_ctrl.drake.results`` to read a saved run) does not load pydrake.
_LAZY = {
    "active_stiffness": "..kinematics.multipoint",
    "write_animation_html": ".animation",
    "DEFAULT_DAMPING": ".controller",
    "GAINS": ".controller",
    "STATUS_FIELDS": ".controller",
    "MultiPointComplianceController": ".controller",
    "Disturbance": ".disturbance",
    "DisturbanceSource": ".disturbance",
    "Pulse": ".disturbance",
    "Step": ".disturbance",
    "LINK_STATUS_FIELDS": ".lcm",
    "PandaCommandGate": ".lcm",
    "PandaLcmNode": ".lcm",
    "lcm_controller_diagram": ".lcm",
    "PandaStation": ".lcm_station",
    "run_with_station": ".lcm_station",
    "simulated_panda_station": ".lcm_station",
    "PointObserver": ".observer",
    "register_obstacles": ".obstacles",
    "JointMap": ".plant",
    "add_arm_plant": ".plant",
    "drake_frame": ".plant",
    "urdf_for_drake": ".plant",
    "SimulationResult": ".results",
    "ArmDiagram": ".simulation",
    "build_diagram": ".simulation",
    "simulate": ".simulation",
}

__all__ = [
    "MultiPointComplianceController",
    "STATUS_FIELDS",
    "DEFAULT_DAMPING",
    "GAINS",
    "Disturbance",
    "DisturbanceSource",
    "Step",
    "Pulse",
    "build_diagram",
    "ArmDiagram",
    "simulate",
    "SimulationResult",
    "PointObserver",
    "active_stiffness",
    "add_arm_plant",
    "urdf_for_drake",
    "drake_frame",
    "JointMap",
    "write_animation_html",
    "register_obstacles",
    "lcm_controller_diagram",
    "PandaLcmNode",
    "PandaCommandGate",
    "LINK_STATUS_FIELDS",
    "simulated_panda_station",
    "PandaStation",
    "run_with_station",
]


def __getattr__(name: str) -> object:
    if name in _LAZY:
        value = getattr(_import_module(_LAZY[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
