"""Warnings a controller logs once: the first fault, fallback and saturation it meets.

The warnings go to the ``multipoint_ctrl.drake.controller`` logger. They are a courtesy to the
person watching a log; the counts of every event live in the controller's Context (its ``status``
output), and nothing here feeds back into any output.
"""

from __future__ import annotations

import logging
import threading

__all__ = ["WarnOnce"]

_log = logging.getLogger("multipoint_ctrl.drake.controller")


class WarnOnce:
    """Log each kind of event the first time it happens (thread-safe)."""

    def __init__(self, owner: str) -> None:
        self._owner = owner
        self._lock = threading.Lock()
        self._seen: set[str] = set()

    def warn(self, kind: str, message: str) -> None:
        """Log ``message`` if no event of ``kind`` was logged before."""
        with self._lock:
            if kind in self._seen:
                return
            self._seen.add(kind)
        _log.warning("%s: %s (logged once; the status output counts every event)", self._owner, message)
