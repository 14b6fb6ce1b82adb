"""The Franka Research 3 on libfranka's torque loop: the only package that imports pylibfranka (extra [franka]).

- :mod:`~multipoint_ctrl.franka.tick`: :class:`FrankaTick`, the control tick with the FR3's defaults
  (:func:`fr3_config`), numpy only: no robot needed;
- :mod:`~multipoint_ctrl.franka.node`: :func:`run_fr3`, the node on the robot (pylibfranka).

``import multipoint_ctrl.franka`` loads neither pylibfranka nor the node: import
``multipoint_ctrl.franka.node`` for the robot.
"""

from .tick import FrankaTick, fr3_config

__all__ = ["FrankaTick", "fr3_config"]
