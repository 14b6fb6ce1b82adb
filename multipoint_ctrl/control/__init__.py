"""The control layer: everything a control tick does, on numpy and scipy alone (no Pinocchio, no pydrake).

- :mod:`~multipoint_ctrl.control.config`: :class:`ControllerConfig`, the controller's options, validated once;
- :mod:`~multipoint_ctrl.control.law`: the impedance terms of eq. (19) and the design of the damping;
- :mod:`~multipoint_ctrl.control.limits`: the torque and torque-rate limits;
- :mod:`~multipoint_ctrl.control.tank`: the energy tank;
- :mod:`~multipoint_ctrl.control.sampling`: whether a sampled loop holds at its period;
- :mod:`~multipoint_ctrl.control.tick`: the tick itself (:class:`ComplianceLaw`) over a small arm model
  (``stiffness(q)``, ``mass_matrix(q)``, ``gravity(q)``), which the Drake controller and the robot
  nodes call.

The modules are imported on demand (``multipoint_ctrl.control.config`` loads no scipy).
"""
