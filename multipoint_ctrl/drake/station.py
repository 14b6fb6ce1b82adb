"""The multi-point controller in Drake's HardwareStation: wired to an arm's driver ports, simulated or over LCM.

A station (``manipulation.station.MakeHardwareStation(scenario)``) is a Diagram whose ports are
those of its drivers: an arm under ``IiwaDriver`` has ``<arm>.state_estimated`` ([q; v], 2 x 7) and,
in ``torque_only`` or ``position_and_torque`` mode, ``<arm>.torque`` (7), plus ``<arm>.position``
in ``position_and_torque``. :func:`add_compliance_controller` adds the controller to the builder the
station is in and wires::

    <arm>.state_estimated -> MultiPointComplianceController -> <arm>.torque
    <arm>.position_measured -> <arm>.position          (position_and_torque only)

The same call works on the simulated station (``hardware=False``: the driver is Drake's
``SimIiwaDriver`` on the scenario's plant) and on its LCM interface (``hardware=True``:
``lcmt_iiwa_command`` / ``lcmt_iiwa_status`` to drake-iiwa-driver).

What the driver does, and so what the controller must not:

* **Gravity.** The iiwa's controller (and ``SimIiwaDriver``, from a plant of the arm and what is
  welded to it: the gripper) adds gravity compensation in both modes: the torque command excludes
  gravity, so the controller's gravity term must be off.
* **Position in position_and_torque.** The torque is an overlay on KUKA's joint impedance
  (drake-iiwa-driver's ``DrakeFRITorqueDriver``: stiffness 1000, 1000, 1000, 500, 500, 500, 500
  N m/rad, damping 1.0): the commanded position is the arm's measured position, so that the spring
  adds no force where the arm rests and the statics are the points' own. KUKA's damping, and the
  spring acting on the lag between the measured and the applied position (about one 5 ms tick:
  ~ k T, 5 N m s/rad at k = 1000 N m/rad), still damp the motion. A commanded position other than
  the measured one (``q_c``, say) adds KUKA's stiffness to ``K_j`` and the points are no longer as
  compliant as asked.
"""

from __future__ import annotations

from typing import Any

from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Diagram, DiagramBuilder, InputPort, OutputPort, System

from ..control.config import ControllerConfig
from ..errors import InputError
from ..kinematics.multipoint import MultiPointCompliance
from .controller import MultiPointComplianceController
from .plant import JointMap

__all__ = ["add_compliance_controller", "driver_controller", "station_arms", "CONTROLLER_NAME"]

#: The controller's name in the builder: ``f"{arm}.{CONTROLLER_NAME}"``.
CONTROLLER_NAME = "multipoint_compliance_controller"


def station_arms(station: System) -> list[str]:
    """The arms of a station that take a torque: the model instances with ``.torque`` and ``.state_estimated`` ports."""
    inputs = {station.get_input_port(i).get_name() for i in range(station.num_input_ports())}
    outputs = {station.get_output_port(i).get_name() for i in range(station.num_output_ports())}
    return sorted(
        n[: -len(".torque")]
        for n in inputs
        if n.endswith(".torque") and f"{n[: -len('.torque')]}.state_estimated" in outputs
    )


def _input(station: System, name: str) -> InputPort | None:
    return station.GetInputPort(name) if station.HasInputPort(name) else None


def _output(station: System, name: str) -> OutputPort | None:
    return station.GetOutputPort(name) if station.HasOutputPort(name) else None


def _station_plant(station: System) -> MultibodyPlant | None:
    """The simulated station's MultibodyPlant (subsystem ``plant``), or None (an LCM interface)."""
    if not isinstance(station, Diagram) or not station.HasSubsystemNamed("plant"):
        return None
    plant: Any = station.GetSubsystemByName("plant")
    return plant if isinstance(plant, MultibodyPlant) else None


def add_compliance_controller(
    builder: DiagramBuilder,
    station: System,
    mp: MultiPointCompliance,
    q_c: Any,
    *,
    arm: str = "iiwa",
    controller: ControllerConfig | None = None,
) -> MultiPointComplianceController:
    """Add the multi-point compliance controller for ``arm`` to ``builder``, wired to the station's driver ports.

    Args:
        builder: the DiagramBuilder that holds ``station``.
        station: a HardwareStation (``MakeHardwareStation(scenario)``) or its LCM interface
            (``hardware=True``) already added to ``builder``.
        mp: the arm (its joints in the driver's order: ``robots.load("iiwa14")`` for an iiwa) and
            its compliance points.
        q_c: the equilibrium ``q_c`` [rad] (m,).
        arm: the arm's model instance name in the scenario (its driver's ports are ``arm + "."``).
        controller: the controller's options (a ``ControllerConfig``); None for the defaults.
            Gravity compensation is refused: the driver compensates gravity.

    Returns:
        The controller (named ``f"{arm}.multipoint_compliance_controller"``).

    Raises:
        InputError: the station has no such arm or it takes no torque (``position_only``), its
            ``<arm>.torque`` is already connected, the arm's size or (in a simulated station) its
            joints do not match ``mp.robot``, or gravity compensation is asked for.
    """
    if not isinstance(builder, DiagramBuilder):
        raise InputError(f"builder: expected a pydrake DiagramBuilder, got {type(builder).__name__}")
    if not isinstance(station, System) or not any(s is station for s in builder.GetSystems()):
        raise InputError(
            f"station: expected a system added to builder (builder.AddSystem(MakeHardwareStation(scenario))), "
            f"got {type(station).__name__} {'not in it' if isinstance(station, System) else ''}".rstrip()
        )
    if not isinstance(mp, MultiPointCompliance):
        raise InputError(f"mp: expected a MultiPointCompliance, got {type(mp).__name__}")
    if not isinstance(arm, str):
        raise InputError(f"arm: expected a model instance name, got {arm!r}")
    torque = _input(station, f"{arm}.torque")
    state = _output(station, f"{arm}.state_estimated")
    if torque is None or state is None:
        position_only = torque is None and state is not None and station.HasInputPort(f"{arm}.position")
        why = (
            f"{arm!r} takes positions only (IiwaDriver control_mode position_only): use torque_only or "
            "position_and_torque"
            if position_only
            else f"got none for {arm!r}"
        )
        raise InputError(
            f"arm: expected an arm whose driver takes a torque (ports '{arm}.torque' and '{arm}.state_estimated'), "
            f"{why}; the station's arms that take one: {station_arms(station)}"
        )
    if builder.IsConnectedOrExported(torque):
        raise InputError(f"arm: expected '{arm}.torque' free, got it already connected or exported")
    m = mp.robot.nv
    if state.size() != 2 * m or torque.size() != m:
        raise InputError(
            f"mp.robot: expected an arm of {torque.size()} joints (the size of '{arm}.torque'), "
            f"got {m} ({mp.robot.name!r})"
        )
    plant = _station_plant(station)
    if plant is not None:
        jm = JointMap.from_plant(plant, mp.robot, arm)  # the arm's joints, matched by name in its instance
        if not jm.identity:
            raise InputError(
                f"mp.robot: expected the joints in the order of model instance {arm!r} "
                f"(the driver's), got {mp.robot.joint_names}"
            )
    ctrl = MultiPointComplianceController(mp, q_c, driver_controller(controller))
    builder.AddSystem(ctrl)
    ctrl.set_name(f"{arm}.{CONTROLLER_NAME}")
    builder.Connect(state, ctrl.get_input_port_estimated_state())
    builder.Connect(ctrl.get_output_port_actuation(), torque)
    position = _input(station, f"{arm}.position")
    if position is not None and not builder.IsConnectedOrExported(position):
        measured = _output(station, f"{arm}.position_measured")
        if measured is None:
            raise InputError(f"station: expected '{arm}.position_measured' to command the position, got none")
        builder.Connect(measured, position)
    return ctrl


def driver_controller(controller: ControllerConfig | None, *, period: float | None = None) -> ControllerConfig:
    """The controller's options for an arm whose driver compensates gravity (the iiwa's, in the station or on LCM).

    Args:
        controller: the options asked for; None for the defaults.
        period: the driver's period [s] where the controller runs sampled at it (an LCM node); None
            keeps ``controller``'s own.

    Returns:
        ``controller`` (with ``period`` set to the driver's where it had none).

    Raises:
        InputError: not a ControllerConfig; gravity compensation asked for; another period than the driver's.
    """
    cfg = ControllerConfig() if controller is None else controller
    if not isinstance(cfg, ControllerConfig):
        raise InputError(f"controller: expected a ControllerConfig or None, got {type(cfg).__name__}")
    if cfg.gravity_compensation:
        raise InputError(
            "controller.gravity_compensation: expected False (the iiwa's driver compensates gravity; the torque "
            "command excludes it), got True"
        )
    if period is None:
        return cfg
    if cfg.period is not None and cfg.period != period:
        raise InputError(f"controller.period: expected None or the driver's period {period:g} s, got {cfg.period:g} s")
    return cfg.replace(period=period)
