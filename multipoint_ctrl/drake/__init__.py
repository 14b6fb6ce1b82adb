"""Drake layer: the multi-point compliance controller as a LeafSystem, the arm's plant, disturbances,
closed-loop simulation and its results. The only package of multipoint_ctrl that imports pydrake.

``MultiPointComplianceController`` (eq. 19 on Drake ports), ``build_diagram`` / ``simulate`` (plant
from the same URDF as the Pinocchio model, a :class:`Disturbance` with a :class:`Step`,
:class:`Pulse` or callable profile, a :class:`SimulationResult` whose point displacements come from
Drake's kinematics), and ``active_stiffness`` (Salisbury's baseline: the end-point alone).
"""

from __future__ import annotations

from .animation import write_animation_html
from .baseline import active_stiffness, bare_robot
from .controller import DEFAULT_DAMPING, GAINS, MultiPointComplianceController
from .disturbance import Disturbance, DisturbanceSource, Pulse, Step
from .obstacles import register_obstacles
from .plant import JointMap, add_arm_plant, drake_frame, urdf_for_drake
from .simulation import ArmDiagram, PointObserver, SimulationResult, build_diagram, simulate

__all__ = [
    "MultiPointComplianceController",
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
    "bare_robot",
    "add_arm_plant",
    "urdf_for_drake",
    "drake_frame",
    "JointMap",
    "write_animation_html",
    "register_obstacles",
]
