"""WarnOnce (drake/diagnostics.py): each kind of event is logged the first time only, from any thread,
on the controller's logger, with its owner and a note that the status output counts every event."""

from __future__ import annotations

import logging
import threading

from multipoint_ctrl.drake.diagnostics import WarnOnce

LOGGER = "multipoint_ctrl.drake.controller"


def test_each_kind_is_logged_once(caplog):
    w = WarnOnce("Ctrl")
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        w.warn("fault", "a NaN velocity")
        w.warn("fault", "another NaN velocity")
        w.warn("fallback", "K_joint is None")
    records = [r for r in caplog.records if r.name == LOGGER]
    assert [r.getMessage() for r in records] == [
        "Ctrl: a NaN velocity (logged once; the status output counts every event)",
        "Ctrl: K_joint is None (logged once; the status output counts every event)",
    ]
    assert all(r.levelno == logging.WARNING for r in records)


def test_each_owner_has_its_own_memory(caplog):
    a, b = WarnOnce("A"), WarnOnce("B")
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        for _ in range(2):
            a.warn("fault", "x")
            b.warn("fault", "x")
    assert [r.getMessage().split(":")[0] for r in caplog.records if r.name == LOGGER] == ["A", "B"]


def test_many_threads_log_a_kind_once(caplog):
    w = WarnOnce("Ctrl")
    start = threading.Barrier(8)

    def run():
        start.wait()
        for _ in range(200):
            w.warn("saturation", "torque limit")

    with caplog.at_level(logging.WARNING, logger=LOGGER):
        threads = [threading.Thread(target=run) for _ in range(8)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    assert len([r for r in caplog.records if r.name == LOGGER]) == 1
