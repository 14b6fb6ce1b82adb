"""Notices: what multipoint_ctrl tells a user, once, about an input it accepts but that may surprise.

A notice is not an error: the call goes on. Each is one line at ``WARNING`` on the logger of the
module that finds it, and each cause is logged once per process (the same arm loaded by every
scenario of a sweep says it once per worker):

=====================================  ===================================================================
logger                                 notices
=====================================  ===================================================================
``multipoint_ctrl.kinematics.robot_model``  ``ArmJointsNotice`` (a gripper, finger or wheel joint kept in ``q``),
                                       ``JointLimitNotice`` (a ``q0`` outside the limits),
                                       ``GravityEffortNotice`` (gravity beyond the effort limits)
``multipoint_ctrl.kinematics.multipoint``   ``PointRowsNotice`` (a point's rows that no joint before it moves)
``multipoint_ctrl.kinematics.load``         ``LoadBucklingNotice`` (a load-corrected ``K_j`` not positive definite)
``multipoint_ctrl.drake.plant``        ``JointDampingNotice`` (the URDF's damping left out of Drake)
``multipoint_ctrl.drake.simulation``   ``GravityOffNotice`` (an arm gravity loads, simulated without compensation)
=====================================  ===================================================================

The record carries the notice's class name as ``record.notice``. To silence them, raise the
level of a logger (``logging.getLogger("multipoint_ctrl").setLevel(logging.ERROR)`` silences all);
to make them errors (in a test suite, or a cautious application), run inside :func:`raising` (or
call ``set_raising(True)``): each notice then raises its class (a
:class:`~multipoint_ctrl.errors.Notice`, also a ``MultipointCtrlError``), every time.

Standard library only: every layer may import it.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Hashable, Iterator
from contextlib import contextmanager

from .errors import Notice

__all__ = ["notify", "raising", "set_raising", "forget"]

_lock = threading.Lock()
_seen: set[tuple[str, Hashable]] = set()
_raise = False


def notify(logger: str, category: type[Notice], key: Hashable, message: str) -> bool:
    """Log ``message`` on ``logger`` once per ``(category, key)``; raise ``category`` inside :func:`raising`.

    Args:
        logger: the logger's name (the module's ``__name__``).
        category: the notice's class.
        key: what makes two notices the same cause (e.g. the URDF and the joints it names).
        message: one line; it names what was found and what to do.

    Returns:
        True where the notice was logged now, False where its cause was logged before.
    """
    line = " ".join(message.split())  # one line, whatever the message was built from
    if _raise:
        raise category(line)
    with _lock:
        if (category.__name__, key) in _seen:
            return False
        _seen.add((category.__name__, key))
    logging.getLogger(logger).warning("%s", line, extra={"notice": category.__name__})
    return True


def set_raising(enabled: bool) -> None:
    """From now on, make each notice raise its class (``True``) or log it once (``False``, the default)."""
    global _raise
    _raise = bool(enabled)


@contextmanager
def raising() -> Iterator[None]:
    """Inside the block, each notice raises its class (a :class:`~multipoint_ctrl.errors.Notice`)."""
    global _raise
    before = _raise
    _raise = True
    try:
        yield
    finally:
        _raise = before


def forget() -> None:
    """Forget the causes logged so far, so that each is logged again once (for tests)."""
    with _lock:
        _seen.clear()
