"""SimulationResult: a closed-loop run's samples as plain arrays, saved to and loaded from .npz / .csv.

No pydrake here: a result loads and plots without Drake.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["SimulationResult"]


@dataclass(eq=False)
class SimulationResult:
    """A simulation's samples, as plain arrays.

    Attributes:
        t: sample times (N,) [s].
        q, v: joint positions and velocities (N, m) [rad, rad/s], in ``mp.robot``'s joint order.
        tau: the controller's torque (N, m) [N m], in joint order.
        force, torque: the applied disturbance (N, 3) [N, N m], world coordinates (zero without one).
        displacements: ``{point: (N, l_i)}``: each observed point's displacement from its pose at
            ``q_equilibrium``, in its task frame at ``q_equilibrium``, rows as the point's
            (``row_names``), from Drake's kinematics [m, rad].
        point_positions: ``{point: (N, 3)}`` world positions of the observed points [m].
        row_names: ``{point: ("x", "y", "rz", ...)}``.
        q_equilibrium: the controller's ``q_c`` (m,).
        joint_names: the joints of ``q``.
        meta: a flat dict of settings (controller, disturbance, simulator), JSON-serialisable.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    displacements: dict[str, np.ndarray]
    point_positions: dict[str, np.ndarray]
    row_names: dict[str, tuple[str, ...]]
    q_equilibrium: np.ndarray
    joint_names: tuple[str, ...]
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def point_names(self) -> list[str]:
        """The observed points, in the order of ``displacements``."""
        return list(self.displacements)

    @property
    def peak(self) -> dict[str, np.ndarray]:
        """``{point: (l_i,)}``: the largest ``|displacement|`` of each row over the run."""
        return {k: np.max(np.abs(d), axis=0) for k, d in self.displacements.items()}

    @property
    def final(self) -> dict[str, np.ndarray]:
        """``{point: (l_i,)}``: the displacement at the last sample."""
        return {k: d[-1].copy() for k, d in self.displacements.items()}

    def __len__(self) -> int:
        return int(self.t.shape[0])

    # ------------------------------------------------------------------ saving
    def save(self, path: str | Path) -> list[Path]:
        """Write ``.npz`` (everything) or ``.csv`` (one wide table) by suffix; without either, both.

        Args:
            path: the file, or the stem of both files.

        Returns:
            The files written.
        """
        path = Path(path)
        if path.suffix == ".npz":
            return [self._save_npz(path)]
        if path.suffix == ".csv":
            return [self._save_csv(path)]
        return [self._save_npz(path.with_name(path.name + ".npz")), self._save_csv(path.with_name(path.name + ".csv"))]

    def _save_npz(self, path: Path) -> Path:
        arrays: dict[str, np.ndarray] = {
            "t": self.t,
            "q": self.q,
            "v": self.v,
            "tau": self.tau,
            "force": self.force,
            "torque": self.torque,
            "q_equilibrium": self.q_equilibrium,
            "joint_names": np.array(self.joint_names),
            "point_names": np.array(self.point_names),
            "meta": np.array(json.dumps(self.meta)),
        }
        for k, name in enumerate(self.point_names):
            arrays[f"disp_{k}"] = self.displacements[name]
            arrays[f"pos_{k}"] = self.point_positions[name]
            arrays[f"rows_{k}"] = np.array(self.row_names[name])
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, **arrays)  # type: ignore[arg-type]
        return path

    def csv_columns(self) -> tuple[list[str], np.ndarray]:
        """The CSV's header and table.

        Returns:
            ``(header, table)``: the column names and the (N, columns) values.
        """
        header = ["t"]
        cols = [self.t[:, None]]
        for prefix, arr in (("q", self.q), ("v", self.v), ("tau", self.tau)):
            header += [f"{prefix}_{j}" for j in self.joint_names]
            cols.append(arr)
        header += ["force_x", "force_y", "force_z", "torque_x", "torque_y", "torque_z"]
        cols += [self.force, self.torque]
        for name in self.point_names:
            header += [f"{name}_d{r}" for r in self.row_names[name]]
            cols.append(self.displacements[name])
            header += [f"{name}_px", f"{name}_py", f"{name}_pz"]
            cols.append(self.point_positions[name])
        return header, np.hstack(cols)

    def _save_csv(self, path: Path) -> Path:
        header, table = self.csv_columns()
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(header)
            for row in table:
                w.writerow([repr(float(x)) for x in row])
        return path

    @classmethod
    def load(cls, path: str | Path) -> SimulationResult:
        """Read a result written by ``save`` to ``.npz``.

        Args:
            path: the ``.npz`` file.

        Returns:
            The result, equal field by field to the one saved.
        """
        with np.load(Path(path), allow_pickle=False) as z:
            names = [str(n) for n in z["point_names"]]
            return cls(
                t=z["t"],
                q=z["q"],
                v=z["v"],
                tau=z["tau"],
                force=z["force"],
                torque=z["torque"],
                displacements={n: z[f"disp_{k}"] for k, n in enumerate(names)},
                point_positions={n: z[f"pos_{k}"] for k, n in enumerate(names)},
                row_names={n: tuple(str(r) for r in z[f"rows_{k}"]) for k, n in enumerate(names)},
                q_equilibrium=z["q_equilibrium"],
                joint_names=tuple(str(j) for j in z["joint_names"]),
                meta=json.loads(str(z["meta"])),
            )

    def __repr__(self) -> str:
        pk = ", ".join(f"{k}: {np.round(v, 4).tolist()}" for k, v in self.peak.items()) if len(self) else ""
        span = f"{self.t[0]:.3g}-{self.t[-1]:.3g} s" if len(self) else "empty"
        return f"SimulationResult(N={len(self)}, t={span}, m={self.q.shape[1]}, peak={{{pk}}})"
