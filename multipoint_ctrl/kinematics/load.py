"""The load's geometric stiffness and the load-corrected joint stiffness (Chen and Kao's conservative congruence).

Sign convention. The controller's spring law is ``tau = -K_j (q - q_c)``; wrenches ``F_i`` held
constant in world coordinates at the compliance points add the joint torque
``g(q) = sum_i J_i(q)^T F_i`` (``J_i``: the point's 6-row ``LOCAL_WORLD_ALIGNED`` Jacobian, rows
``[v; w]``, wrench ``[f; t]``). The static equilibrium is ``K_j (q - q_c) = g(q)``. An extra joint
torque ``d tau`` (e.g. ``J^T dF`` from an extra point force) moves it by ``dq`` with
``(K_j - dg/dq) dq = d tau``, so the arm's tangent stiffness under the load is

    ``K_t = K_j + K_g``,   ``K_g(q) = - d/dq ( sum_i J_i(q)^T F_i )``,

and the points move ``J K_t^{-1} J^T dF``. ``K_g`` positive along a motion means the load stiffens
the arm there (a hanging load), negative that it softens it (a pushing load: buckling where
``K_t`` loses definiteness). :func:`solve_loaded` returns ``K_j = K_paper - K_g`` so that
``K_t = K_paper`` and the tangent compliance at the loaded configuration is the unloaded solution's.

``dg/dq`` is analytic: for joints ``k, j`` with motion columns ``[v_k; w_k]`` of the point's
Jacobian (``w`` the world axis of a revolute joint, 0 for a prismatic one) and joint indices
ordered from the base (Pinocchio's depth-first order: in one chain an ancestor has the smaller
index), ``d[v_j; w_j]/dq_k = [w_k x v_j; w_k x w_j]`` for ``k <= j`` and ``[w_j x v_k; 0]`` for
``k > j`` (the kinematic Hessian, as ``pinocchio.computeJointKinematicHessians`` gives it). So
``(dg/dq)[j, k] = f . (w_k x v_j) + t . (w_k x w_j)`` for ``k <= j`` and ``f . (w_j x v_k)`` for
``k > j``: symmetric for pure forces (a force constant in world is conservative), not for torques
(a torque constant in world is not: its part ``t . (w_k x w_j)`` sits below the diagonal only).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..core import validate as V
from ..errors import InputError, LoadBucklingNotice
from ..notices import notify
from .multipoint import MultiPointCompliance

__all__ = ["geometric_stiffness", "solve_loaded", "DEFAULT_FLOOR"]

#: The smallest eigenvalue :func:`solve_loaded` lets the symmetric part of ``K_j`` have, as a
#: fraction of the largest eigenvalue of the unloaded ``K_j``. A floor of zero would leave a motion
#: with no restoring stiffness (``K_j`` singular, ``C_j = K_j^{-1}`` undefined, the unloaded arm
#: free to drift); 1e-6 keeps ``cond(K_j) <= 1e6``, so that ``K_j^{-1}`` loses at most six of the
#: sixteen digits, while moving ``K_j`` by no more than 1e-6 of its norm beyond the clipping itself.
DEFAULT_FLOOR = 1e-6


def _wrench_items(mp: MultiPointCompliance, wrenches: object) -> list[tuple[int, np.ndarray]]:
    """``(point index, (6,) world wrench)`` of each entry of ``wrenches``, validated."""
    if not isinstance(wrenches, Mapping):
        raise InputError(f"wrenches: expected a dict {{point name: (6,) world wrench}}, got {type(wrenches).__name__}")
    names = mp.point_names
    out = []
    for name, F in wrenches.items():
        if name not in names:
            raise InputError(f"wrenches: expected names of the static points {names}, got {name!r}")
        out.append((names.index(name), V.vector(F, f"wrenches[{name!r}]", 6)))
    return out


def geometric_stiffness(mp: MultiPointCompliance, q: Any, wrenches: Mapping[str, Any]) -> np.ndarray:
    """``K_g(q) = - d/dq sum_i J_i(q)^T F_i`` (nv x nv) [N m/rad] for world wrenches held at the points.

    Args:
        mp: the arm and its points.
        q: the configuration (nq,).
        wrenches: ``{point name: [fx, fy, fz, tx, ty, tz]}`` [N, N m], in world coordinates, applied at
            the point (its frame plus offset), constant as the arm moves; points left out carry none.

    The arm's tangent stiffness under the load is ``K_j + K_g`` (module docstring). Analytic, from
    each point's 6-row ``LOCAL_WORLD_ALIGNED`` Jacobian; symmetric where the wrenches are pure forces.
    """
    if not isinstance(mp, MultiPointCompliance):
        raise InputError(f"mp: expected a MultiPointCompliance, got {type(mp).__name__}")
    q = mp.robot.check_q(q)
    items = _wrench_items(mp, wrenches)
    m = mp.nv
    dg = np.zeros((m, m))
    below = np.tril(np.ones((m, m), dtype=bool))  # [j, k] with k <= j
    with mp.lock:
        mp.robot.update(q)
        jacobians = [(np.array(mp.robot.frame_jacobian(mp.static.frame_ids[k])), F) for k, F in items]
    for J6, F in jacobians:
        v, w = J6[:3].T, J6[3:].T  # (m, 3): joint j's linear and angular motion of the point
        f, t = F[:3], F[3:]
        # lower[j, k] = f . (w_k x v_j) + t . (w_k x w_j); upper[j, k] = f . (w_j x v_k)
        lower = np.cross(w[None, :, :], v[:, None, :]) @ f + np.cross(w[None, :, :], w[:, None, :]) @ t
        upper = np.cross(w[:, None, :], v[None, :, :]) @ f
        dg += np.where(below, lower, upper)
    return -dg


def solve_loaded(
    mp: MultiPointCompliance, q: Any, wrenches: Mapping[str, Any], *, floor: float = DEFAULT_FLOOR
) -> np.ndarray:
    """The joint stiffness ``K_j = K_paper(q) - K_g(q, F)`` whose tangent compliance under the load is the unloaded one.

    Args:
        mp: the arm, its points and their ``C*``.
        q: the loaded configuration (nq,).
        wrenches: the held world wrenches, as :func:`geometric_stiffness` takes them.
        floor: the smallest eigenvalue of the result's symmetric part, as a fraction of the largest
            eigenvalue of ``K_paper`` (:data:`DEFAULT_FLOOR`, which says why).

    ``K_paper`` is ``mp.stiffness(q)``: the unloaded solution, ``J C_j J^T = C*`` where ``C*`` is
    achievable. With ``K_t = K_j + K_g = K_paper``, the points' motion under a small extra force at
    ``q`` is ``J K_paper^{-1} J^T dF``. Where the symmetric part of ``K_paper - K_g`` is not positive
    definite, the load alone stiffens the arm beyond what ``C*`` asks along some motion, and meeting
    ``C*`` there needs a negative joint stiffness: an arm that the load holds up and that diverges
    when the load goes. The result is then the closest matrix (Frobenius) whose symmetric part has
    eigenvalues of at least the floor: the skew part kept, the symmetric part's eigenvalues clipped
    (Higham 1988), with a :class:`~multipoint_ctrl.errors.LoadBucklingNotice`. Clipping only adds
    stiffness, so the tangent stiffness stays at least ``K_paper``: stiffer than asked along those
    motions, never buckled. With held torques ``K_g`` is not symmetric, and neither is the result.
    """
    floor = V.finite_scalar(floor, "floor")
    if not 0.0 < floor < 1.0:
        raise InputError(f"floor: expected a fraction in (0, 1), got {floor}")
    K_paper, reason = mp.stiffness(q)
    if K_paper is None:
        raise InputError(f"q: the unloaded solution has no joint stiffness here: {reason}")
    K = K_paper - geometric_stiffness(mp, q, wrenches)
    sym, skew = 0.5 * (K + K.T), 0.5 * (K - K.T)
    lam, vec = np.linalg.eigh(sym)
    lo = floor * float(np.linalg.eigvalsh(0.5 * (K_paper + K_paper.T))[-1])
    if lam[0] >= lo:
        return K
    n_neg = int(np.count_nonzero(lam < lo))
    notify(
        __name__,
        LoadBucklingNotice,
        (mp.robot.name, tuple(mp.point_names), n_neg),
        f"{mp.robot.name}: the load-corrected joint stiffness K_paper - K_g is not positive definite ({n_neg} "
        f"eigenvalue{'s' if n_neg > 1 else ''} of its symmetric part below {lo:.3g} N m/rad, the smallest "
        f"{lam[0]:.3g}): the held load stiffens the arm beyond C* along that motion, and meeting C* would need "
        "a negative joint stiffness, on which the arm diverges when the load goes (it buckles at these gains). "
        "Used the closest positive definite K_j (eigenvalues clipped): stiffer than C* there",
    )
    clipped: np.ndarray = (vec * np.maximum(lam, lo)) @ vec.T + skew
    return clipped
