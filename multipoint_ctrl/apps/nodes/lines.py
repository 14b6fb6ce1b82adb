"""The simulated nodes' line of each second, printed as the simulation passes it (not collected to the end)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["SecondLines"]


class SecondLines:
    """Called at each tick of a simulated run; says one line each simulated second.

    Each line reads ``t   S s | commands N/s | WHAT``: the second, the commands that arrived in it
    and ``describe(q)`` at its end.

    Args:
        describe: what the line says of the arm's joint positions ``q`` [rad] (e.g. how far a point moved).
        say: where the lines go.
    """

    def __init__(self, describe: Callable[[np.ndarray], str], say: Callable[[str], None]) -> None:
        self.describe, self.say = describe, say
        self.t = 0.0  # the last tick's time [s]
        self._next, self._commands = 1.0, 0

    def __call__(self, t: float, q: np.ndarray, commands: int) -> None:
        """One tick: its time [s], the joint positions [rad] and the commands that arrived so far."""
        self.t = t
        if t < self._next - 1e-9:
            return
        self.say(f"t {self._next:5.1f} s | commands {commands - self._commands:4d}/s | {self.describe(q)}")
        self._next, self._commands = self._next + 1.0, commands
