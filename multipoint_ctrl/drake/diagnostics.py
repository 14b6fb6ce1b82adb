"""ControllerDiagnostics: what a controller's fallbacks have done, counted and warned about once.

The warnings go to the ``multipoint_ctrl.drake.controller`` logger, the controller's.
"""

from __future__ import annotations

import logging
import threading

import numpy as np

__all__ = ["ControllerDiagnostics"]

_log = logging.getLogger("multipoint_ctrl.drake.controller")


class ControllerDiagnostics:
    """What a controller's fallbacks have done so far: counters and warn-once flags.

    Diagnostics only: they are written by the evaluations and read by the user, never by any output
    of the controller. Thread-safe (a lock guards every update).

    Attributes:
        fallback_count: evaluations of the per-state gains that used ``K_j(q_c)`` (or ``B_j(q_c)``)
            because ``K_j(q)`` (or the modal damping) could not be had.
        nonfinite_count: evaluations that sent zero torque because the torque was not finite.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.fallback_count = 0
        self.nonfinite_count = 0
        self._warned_fallback = False
        self._warned_nonfinite = False

    def record_fallback(self, q: np.ndarray, reason: str) -> None:
        """Count one fallback to the equilibrium gains at ``q``; warn the first time."""
        with self._lock:
            self.fallback_count += 1
            first, self._warned_fallback = not self._warned_fallback, True
        if first:
            _log.warning(
                "MultiPointComplianceController: no usable K_joint at q = %s (%s); using K_joint at "
                "q_equilibrium instead (warned once; see fallback_count)",
                np.array2string(np.asarray(q), precision=4),
                reason,
            )

    def record_nonfinite(self) -> None:
        """Count one non-finite torque replaced by zero; warn the first time."""
        with self._lock:
            self.nonfinite_count += 1
            first, self._warned_nonfinite = not self._warned_nonfinite, True
        if first:
            _log.warning(
                "MultiPointComplianceController: non-finite torque (state or desired state not "
                "finite?); sending zero torque instead (warned once)"
            )

    def __repr__(self) -> str:
        return f"ControllerDiagnostics(fallback_count={self.fallback_count}, nonfinite_count={self.nonfinite_count})"
