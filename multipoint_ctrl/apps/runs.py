"""The runners' skeleton: closed-loop runs simulated in turn, each timed and told in one line, and their output folder.

Every application that runs the arm (the paper's experiment, the obstacle scene, the Panda demo)
describes its runs as :class:`Run` records, hands them to :func:`run_all` and writes what it made
through :func:`write_outputs`; :func:`disturbance` is the one way they build a push at a point, and
:func:`text_table` the one way they print a table of runs.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ..control.config import ControllerConfig
from ..errors import InputError
from ..kinematics.multipoint import MultiPointCompliance
from .output import staged_output

if TYPE_CHECKING:
    from ..drake import Disturbance, SimulationResult

__all__ = ["Run", "run_all", "disturbance", "write_outputs", "text_table", "PROFILES"]

#: The time profiles of a disturbance: a pulse of a given length, or a step held to the end.
PROFILES = ("pulse", "step")


@dataclass(frozen=True)
class Run:
    """One closed-loop run: the arm and its points, where it starts, what pushes it, how it is controlled.

    Args:
        label: the run's name in the progress line.
        mp: the controller's arm and compliance points.
        q_c: the equilibrium [rad].
        duration: simulated time [s].
        disturbance: the push, or None.
        controller: the controller's options.
        observe: the points whose displacements are logged (default ``mp``'s).
        time_step: the plant's time step [s] (0: continuous).
        sample_dt: the logging period [s].
        tags: what the runner needs back with the result (profile, damping, ...).
    """

    label: str
    mp: MultiPointCompliance
    q_c: np.ndarray
    duration: float
    disturbance: Disturbance | None
    controller: ControllerConfig
    observe: Any = None
    time_step: float = 0.0
    sample_dt: float = 5e-3
    tags: Mapping[str, Any] = field(default_factory=dict)


def run_all(runs: Sequence[Run]) -> Iterator[tuple[str, Run, SimulationResult, float]]:
    """Simulate each run in turn: ``(counter, run, result, wall-clock time [s])``.

    ``counter`` is ``"[k/n]"``, the start of the run's progress line.
    """
    from ..drake import simulate

    for k, run in enumerate(runs, start=1):
        t0 = time.perf_counter()
        res = simulate(
            run.mp,
            run.q_c,
            run.duration,
            run.disturbance,
            observe=run.observe,
            controller=run.controller,
            time_step=run.time_step,
            sample_dt=run.sample_dt,
        )
        yield f"[{k}/{len(runs)}]", run, res, time.perf_counter() - t0


def disturbance(
    frame: str,
    profile: str,
    *,
    start: float,
    pulse_duration: float,
    force: ArrayLike,
    torque: ArrayLike | None = None,
    offset: ArrayLike | None = None,
) -> Disturbance:
    """A push at ``offset`` [m] in ``frame``: a ``pulse_duration`` [s] pulse or a held step, from ``start`` [s].

    Raises:
        InputError: a profile other than :data:`PROFILES`.
    """
    from ..drake import Disturbance, Pulse, Step

    if profile == "pulse":
        shape: Pulse | Step = Pulse(start, pulse_duration)
    elif profile == "step":
        shape = Step(start, None)
    else:
        raise InputError(f"profile: expected one of {', '.join(map(repr, PROFILES))}, got {profile!r}")
    return Disturbance(
        frame,
        np.zeros(3) if offset is None else np.asarray(offset, dtype=float),
        force=np.asarray(force, dtype=float),
        torque=np.zeros(3) if torque is None else np.asarray(torque, dtype=float),
        profile=shape,
    )


def write_outputs(out_dir: str | Path, command: str, make: Callable[[Path], dict[str, Path]]) -> dict[str, Path]:
    """Run ``make(folder)`` in a staged folder and move what it wrote into ``out_dir`` once it is complete.

    Args:
        out_dir: the output folder (created; not the empty name).
        command: the command recorded in the run's marker.
        make: writes the run's files into the folder it is given; returns ``{what: path}``.

    Returns:
        ``{what: path}`` of the files, at their place in ``out_dir``.
    """
    with staged_output(out_dir, command) as out:
        staged = {k: p.relative_to(out) for k, p in make(out).items()}
    final = Path(out_dir)
    return {k: final / rel for k, rel in staged.items()}


def text_table(header: Sequence[str], rows: Iterable[Sequence[str]], *, left: int = 1, key: str = "") -> str:
    """A plain-text table: each column as wide as its widest cell, the first ``left`` columns to the left.

    Args:
        header: the column titles (with their units).
        rows: the cells, as text.
        left: how many leading columns hold text (left-aligned); the others hold numbers (right-aligned).
        key: a line under the table that says what the columns mean.

    Returns:
        The header, a rule, the rows and the key (no trailing newline).
    """
    cells = [list(r) for r in rows]
    for r in cells:
        if len(r) != len(header):
            raise InputError(f"rows: expected {len(header)} cells a row, got {len(r)}: {r}")
    widths = [max([len(h), *(len(c[k]) for c in cells)]) for k, h in enumerate(header)]

    def join(row: Sequence[str]) -> str:
        pairs = enumerate(zip(row, widths, strict=True))
        return "  ".join(x.ljust(w) if k < left else x.rjust(w) for k, (x, w) in pairs)

    first = join(header)
    lines = [first, "-" * len(first)] + [join(c) for c in cells]
    if key:
        lines.append(key)
    return "\n".join(lines)
