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

**The closed loop** (:func:`loaded_gains`). A controller whose gains do not depend on the measured
``q`` (``gains="desired"``) has tangent stiffness ``K_j + K_g(q*)`` at its loaded equilibrium ``q*``,
with ``K_g`` at ``q*``, not at ``q_c``. Meeting ``C*`` there asks ``K_j = K_paper(q*) - K_g(q*)``
(in the square case nothing else will do). Keeping the set-point at ``q_c`` then makes ``q*`` the
root of ``(K_paper(q*) - K_g(q*)) (q* - q_c) = g(q*)``, a branch that turns back (a limit point)
on the paper arm near 6.5 N along ``-y``: beyond it no equilibrium near ``q_c`` exists, and the only
ones left have the end-point tens of centimetres away. So the load-aware law moves the set-point
with the load instead: ``q*`` is where an arm of tangent compliance ``C*`` all along the loading
goes (:func:`loaded_equilibrium`, a path that always exists), and the law is
``tau = -K (q - q*) - sum_i J_i(q*)^T F_i`` with ``K = solve_loaded(q*)``: its equilibrium is ``q*``
by construction and its tangent stiffness there ``K_paper(q*)``, exactly.

**Equilibria of a set-point held at q_c** (:func:`held_setpoint_branch` for a constant ``K_j``, the
paper's law; :func:`corrected_setpoint_branch` for the correction evaluated at the equilibrium) are
followed from ``q_c`` as the load grows by pseudo-arclength continuation (:func:`follow_branch`),
which passes the folds; :func:`fold_of` finds the first, and :func:`tangent_compliance` gives the
points' motion under a small extra wrench at any of them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

from ..core import validate as V
from ..errors import InputError, LoadBucklingNotice
from ..notices import notify
from .multipoint import MultiPointCompliance

__all__ = [
    "geometric_stiffness",
    "solve_loaded",
    "DEFAULT_FLOOR",
    "LoadedGains",
    "loaded_equilibrium",
    "loaded_gains",
    "load_torque",
    "stacked_wrenches",
    "point_wrenches_from_torque",
    "PATH_STEP",
    "MAX_PATH_STEPS",
    "Branch",
    "follow_branch",
    "held_setpoint_branch",
    "tangent_compliance",
    "corrected_setpoint_branch",
    "fold_of",
]

#: The smallest eigenvalue :func:`solve_loaded` lets the symmetric part of ``K_j`` have, as a
#: fraction of the largest eigenvalue of the unloaded ``K_j``. A floor of zero would leave a motion
#: with no restoring stiffness (``K_j`` singular, ``C_j = K_j^{-1}`` undefined, the unloaded arm
#: free to drift); 1e-6 keeps ``cond(K_j) <= 1e6``, so that ``K_j^{-1}`` loses at most six of the
#: sixteen digits, while moving ``K_j`` by no more than 1e-6 of its norm beyond the clipping itself.
DEFAULT_FLOOR = 1e-6


def _wrench_items(mp: MultiPointCompliance, wrenches: object, arg: str = "wrenches") -> list[tuple[int, np.ndarray]]:
    """``(point index, (6,) world wrench)`` of each entry of ``wrenches``, validated (finite)."""
    if not isinstance(wrenches, Mapping):
        raise InputError(f"{arg}: expected a dict {{point name: (6,) world wrench}}, got {type(wrenches).__name__}")
    names = mp.point_names
    out = []
    for name, F in wrenches.items():
        if name not in names:
            raise InputError(f"{arg}: expected names of the static points {names}, got {name!r}")
        out.append((names.index(name), V.vector(F, f"{arg}[{name!r}]", 6)))
    return out


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` over the last axis, broadcast.

    ``np.cross`` without its axis handling, which costs more than the product itself on these small arrays.
    """
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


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
        lower = _cross(w[None, :, :], v[:, None, :]) @ f + _cross(w[None, :, :], w[:, None, :]) @ t
        upper = _cross(w[:, None, :], v[None, :, :]) @ f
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


# ---------------------------------------------------------------------------------- the loaded set-point
#: The largest joint motion [rad] of one Runge-Kutta step of :func:`loaded_equilibrium`'s path. The
#: path's curvature comes from ``J(q)`` and ``K_paper(q)``, which change on the scale of a radian on
#: these arms: RK4's error per step is then about ``h^5`` (1e-9 rad for 0.02 rad steps).
PATH_STEP = 0.02

#: The most Runge-Kutta steps :func:`loaded_equilibrium` takes for one change of the load.
MAX_PATH_STEPS = 400


class LoadedGains(NamedTuple):
    """The load-aware law's torque field ``tau = -K (q - q_star) - bias`` (:func:`loaded_gains`)."""

    K: np.ndarray  #: ``K_paper(q*) - K_g(q*, F)`` (m x m) [N m/rad], clipped to positive definite where needed
    q_star: np.ndarray  #: the loaded equilibrium ``q*`` (m,) [rad]
    bias: np.ndarray  #: ``sum_i J_i(q*)^T F_i`` (m,) [N m]: the load's joint torque at ``q*``
    clipped: bool  #: whether ``K`` was clipped (:func:`solve_loaded`): the tangent compliance is then stiffer than C*


def stacked_wrenches(mp: MultiPointCompliance, wrenches: Any, name: str = "wrenches") -> dict[str, np.ndarray]:
    """``{point name: (6,) world wrench}`` from a dict or from a vector stacked 6 per static point.

    Args:
        mp: the arm and its points (the order of :attr:`MultiPointCompliance.point_names`).
        wrenches: ``{name: [fx, fy, fz, tx, ty, tz]}`` or the (6 n,) vector of every static point's
            world wrench in that order [N, N m].
        name: how errors name the argument.

    Raises:
        InputError: an unknown point name, a wrench of the wrong length or a non-finite entry.
    """
    if isinstance(wrenches, Mapping):
        return {mp.point_names[k]: F for k, F in _wrench_items(mp, wrenches, name)}
    n = len(mp.point_names)
    W = V.vector(wrenches, name, 6 * n)
    return {p: W[6 * k : 6 * k + 6] for k, p in enumerate(mp.point_names)}


def load_torque(mp: MultiPointCompliance, q: np.ndarray, wrenches: Mapping[str, np.ndarray]) -> np.ndarray:
    """``sum_i J_i(q)^T F_i`` (nv,) [N m]: the joint torque of world wrenches held at the points."""
    names = mp.point_names
    out = np.zeros(mp.nv)
    with mp.lock:
        mp.robot.update(q)
        for p, F in wrenches.items():
            out += mp.robot.frame_jacobian(mp.static.frame_ids[names.index(p)]).T @ F
    return out


def loaded_equilibrium(
    mp: MultiPointCompliance,
    q_c: Any,
    wrenches: Any,
    *,
    start: tuple[Any, Any] | None = None,
) -> np.ndarray:
    """The configuration ``q*`` an arm whose tangent compliance is ``C*`` all along reaches under the load.

    Args:
        mp: the arm, its points and their ``C*``.
        q_c: the unloaded equilibrium (nq,) [rad].
        wrenches: the held world wrenches (a dict or the stacked vector, :func:`stacked_wrenches`).
        start: ``(q*, wrenches)`` of an earlier call with the same ``q_c``, to continue from (a load that
            changes a little at a time); default: from ``q_c`` and no load.

    The load grows along ``s`` from the start's to ``wrenches``; at each ``s`` the arm's tangent
    stiffness is ``K_paper(q)`` (what :func:`loaded_gains` gives it), so
    ``dq/ds = K_paper(q)^{-1} sum_i J_i(q)^T dF_i/ds``, integrated with RK4 in steps of at most
    :data:`PATH_STEP` of joint motion. The points then move ``J K_paper^{-1} J^T dF = C* dF`` at every
    step: where ``C*`` is achieved (square and under-constrained problems, task frames fixed in world),
    each point ends at its pose at ``q_c`` plus ``C*`` times the load in its task frame, and the
    virtual points do not move. The path always exists (``K_paper`` is positive definite), unlike the
    equilibrium of a set-point held at ``q_c`` with ``K_paper(q*) - K_g(q*)``, which folds (module
    docstring of :mod:`~multipoint_ctrl.kinematics.load` and ``docs/load.md``).
    """
    q_c = mp.robot.check_q(q_c, "q_c")
    target = stacked_wrenches(mp, wrenches)
    if start is None:
        q = q_c.copy()
        base = {p: np.zeros(6) for p in target}
    else:
        q = mp.robot.check_q(start[0], "start[0]").copy()
        base = stacked_wrenches(mp, start[1], "start[1]")
    dF = {p: target[p] - base[p] for p in target}
    if not any(np.any(f) for f in dF.values()):
        return q

    def rate(x: np.ndarray) -> np.ndarray:
        K, reason = mp.stiffness(x)
        if K is None:
            raise InputError(f"wrenches: the loaded path reaches a configuration without a joint stiffness: {reason}")
        out: np.ndarray = np.linalg.solve(K, load_torque(mp, x, dF))
        return out

    k1 = rate(q)
    n = int(min(MAX_PATH_STEPS, max(1, math.ceil(float(np.abs(k1).max()) / PATH_STEP))))
    h = 1.0 / n
    for step in range(n):
        if step:
            k1 = rate(q)
        k2 = rate(q + 0.5 * h * k1)
        k3 = rate(q + 0.5 * h * k2)
        k4 = rate(q + h * k3)
        q = q + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    if not np.isfinite(q).all():
        raise InputError("wrenches: the loaded path left the finite configurations")
    return q


def loaded_gains(
    mp: MultiPointCompliance,
    q_c: Any,
    wrenches: Any,
    *,
    start: tuple[Any, Any] | None = None,
    floor: float = DEFAULT_FLOOR,
) -> LoadedGains:
    """The load-aware law: its tangent compliance at its loaded equilibrium is ``C*``.

    Args:
        mp: the arm, its points and their ``C*``.
        q_c: the unloaded equilibrium (nq,) [rad].
        wrenches: the held world wrenches (a dict or the stacked vector, :func:`stacked_wrenches`).
        start: as :func:`loaded_equilibrium`'s.
        floor: as :func:`solve_loaded`'s.

    With ``q* = loaded_equilibrium(mp, q_c, wrenches)``, ``K = solve_loaded(mp, q*, wrenches)`` and
    ``bias = sum_i J_i(q*)^T F_i``, the law ``tau = -K (q - q*) - bias`` does not depend on the
    measured ``q`` through its gains, so under the held load its static equilibrium is ``q*`` (the
    torque there is ``-bias``, the load's torque's opposite) and its tangent stiffness there is
    exactly ``K + K_g(q*) = K_paper(q*)``: the points' motion under a small extra force is
    ``J(q*) K_paper(q*)^{-1} J(q*)^T dF = C* dF``. Without a load it is the unloaded law at ``q_c``.
    """
    q_star = loaded_equilibrium(mp, q_c, wrenches, start=start)
    items = stacked_wrenches(mp, wrenches)
    K_paper, _ = mp.stiffness(q_star)
    K = solve_loaded(mp, q_star, items, floor=floor)
    clipped = K_paper is None or not np.array_equal(K, K_paper - geometric_stiffness(mp, q_star, items))
    return LoadedGains(K, q_star, load_torque(mp, q_star, items), bool(clipped))


def point_wrenches_from_torque(mp: MultiPointCompliance, q: Any, tau_ext: Any, *, rcond: float = 1e-6) -> np.ndarray:
    """The points' world wrenches (6 n,) that best explain an external joint torque (least squares).

    Args:
        mp: the arm and its points.
        q: the configuration (nq,) [rad].
        tau_ext: the external joint torque (nv,) [N m] (a momentum observer's, a robot's
            ``tau_ext_hat_filtered`` in Drake's sign: the torque the environment applies).
        rcond: relative cut-off of the pseudo-inverse's singular values.

    ``f = (J^T)^+ tau_ext`` over the stacked task Jacobian ``J`` (the points' controlled rows, in their
    task frames), each point's rows then turned into a world wrench (zeros in the rows it does not
    control). Where ``J^T`` has full column rank (the paper's square arm) and the load acts on those
    rows, this is the load itself; elsewhere the smallest wrenches that explain ``tau_ext``.
    """
    q = mp.robot.check_q(q)
    tau = V.vector(tau_ext, "tau_ext", mp.nv)
    J = mp.jacobian(q)
    f = np.linalg.pinv(J.T, rcond=rcond) @ tau
    R = mp.task_rotations(q)
    out = np.zeros(6 * len(mp.points))
    for k, p in enumerate(mp.points):
        w_T = np.zeros(6)
        w_T[list(p.rows)] = f[mp.slices[p.name]]
        R_WT = R[p.name]
        out[6 * k : 6 * k + 3] = R_WT @ w_T[:3]
        out[6 * k + 3 : 6 * k + 6] = R_WT @ w_T[3:]
    return out


# ------------------------------------------------------------- the equilibrium of a fixed set-point
class Branch(NamedTuple):
    """Points ``(q, lam)`` of a branch of equilibria followed from the unloaded one (:func:`follow_branch`)."""

    q: np.ndarray  #: (n, m) the configurations along the branch [rad]
    load: np.ndarray  #: (n,) the load's scale ``lam`` at each
    det_sign: np.ndarray  #: (n,) the sign of ``det(dR/dq)`` at each: it changes where the branch folds


def follow_branch(
    residual: Any,
    jacobian: Any,
    q0: Any,
    *,
    ds: float = 0.1,
    load_max: float = 8.0,
    max_steps: int = 400,
    tol: float = 1e-12,
    fall: float = 1.0,
) -> Branch:
    """Pseudo-arclength continuation of ``R(q, lam) = 0`` from ``(q0, 0)``, towards growing ``lam``.

    Args:
        residual: ``R(x)`` (m,) of ``x = [q, lam]`` (m + 1,).
        jacobian: ``dR/dx`` (m, m + 1) at ``x``.
        q0: the equilibrium at ``lam = 0`` (m,).
        ds: the arclength step in ``x``.
        load_max: stop once ``lam`` exceeds it.
        max_steps: stop after this many steps.
        tol: the corrector's step at which it stops.
        fall: stop once ``lam`` has fallen this far below its largest (past a fold).

    The predictor steps ``ds`` along the tangent (the null vector of ``dR/dx``, its orientation kept
    from step to step); the corrector solves ``R = 0`` with ``t . (x - x_pred) = 0`` by chord iterations (the last
    point's Jacobian). Unlike a
    continuation in ``lam`` itself, this passes a fold (a limit point, where ``dR/dq`` is singular and
    ``lam`` turns back).

    Raises:
        InputError: a corrector that does not converge (the residual above ``1e-9``).
    """
    x = np.r_[np.asarray(q0, dtype=float), 0.0]
    Jx = jacobian(x)
    t = np.linalg.svd(Jx)[2][-1]
    t *= np.sign(t[-1])
    qs, lams, signs = [x[:-1]], [0.0], [float(np.sign(np.linalg.det(Jx[:, :-1])))]
    for _ in range(max_steps):
        xp = x + ds * t
        y = xp.copy()
        # chord iterations: the bordered matrix of the last point, whose residual costs far less than
        # a Jacobian where that is a finite difference; they contract by about ds times the curvature
        lu = np.vstack([Jx, t])
        for _ in range(50):
            dy = np.linalg.solve(lu, -np.r_[residual(y), t @ (y - xp)])
            y += dy
            if np.abs(dy).max() < tol:
                break
        if not np.abs(residual(y)).max() < 1e-9:
            raise InputError(f"the continuation's corrector did not converge at load {y[-1]:.4g}")
        Jx = jacobian(y)
        tn = np.linalg.svd(Jx)[2][-1]
        x, t = y, tn * np.sign(tn @ t)
        qs.append(x[:-1])
        lams.append(float(x[-1]))
        signs.append(float(np.sign(np.linalg.det(Jx[:, :-1]))))
        if x[-1] > load_max or x[-1] < max(lams) - fall:
            break
    return Branch(np.array(qs), np.array(lams), np.array(signs))


def held_setpoint_branch(
    mp: MultiPointCompliance,
    q_c: Any,
    K: Any,
    wrenches: Mapping[str, Any],
    **kwargs: Any,
) -> Branch:
    """The equilibria of ``K (q - q_c) = lam sum_i J_i(q)^T F_i`` for a constant ``K``, from ``q_c`` as ``lam`` grows.

    Args:
        mp: the arm and its points.
        q_c: the set-point, the unloaded equilibrium (nq,) [rad].
        K: the constant joint stiffness (m x m) [N m/rad] (the paper's law: ``mp.stiffness(q_c)``).
        wrenches: the unit load ``F_i`` (world wrenches, as :func:`geometric_stiffness` takes them).
        kwargs: :func:`follow_branch`'s options.

    ``dR/dq = K + K_g(q, lam F)`` is the arm's tangent stiffness under the load, so the branch folds
    where that loses definiteness: the tangent compliance grows without bound as the fold nears, and
    beyond it no equilibrium near ``q_c`` exists.
    """
    q_c = mp.robot.check_q(q_c, "q_c")
    K = np.asarray(K, dtype=float)
    W = stacked_wrenches(mp, wrenches)

    def residual(x: np.ndarray) -> np.ndarray:
        out: np.ndarray = K @ (x[:-1] - q_c) - x[-1] * load_torque(mp, x[:-1], W)
        return out

    def jacobian(x: np.ndarray) -> np.ndarray:
        q, lam = x[:-1], x[-1]
        return np.column_stack([K + lam * geometric_stiffness(mp, q, W), -load_torque(mp, q, W)])

    return follow_branch(residual, jacobian, q_c, **kwargs)


def tangent_compliance(mp: MultiPointCompliance, q: Any, K_t: Any) -> dict[str, np.ndarray]:
    """``{point: J_p(q) K_t^-1 J_e(q)^T}`` (6 x 6) of each point: its motion under a small extra wrench at each point.

    Args:
        mp: the arm and its points.
        q: the configuration (nq,) [rad].
        K_t: the arm's tangent stiffness there (m x m) [N m/rad] (``K_j + K_g``).

    Returns:
        ``{"p/e": block}`` for every pair of points ``p``, ``e``: point ``p``'s world-aligned motion
        (``[v; w]``) per unit world wrench (``[f; t]``) at point ``e``.
    """
    q = mp.robot.check_q(q)
    with mp.lock:
        mp.robot.update(q)
        Js = {p: np.array(mp.robot.frame_jacobian(mp.static.frame_ids[k])) for k, p in enumerate(mp.point_names)}
    out = {}
    for e, Je in Js.items():
        X = np.linalg.solve(np.asarray(K_t, dtype=float), Je.T)
        for p, Jp in Js.items():
            out[f"{p}/{e}"] = Jp @ X
    return out


def corrected_setpoint_branch(mp: MultiPointCompliance, q_c: Any, wrenches: Mapping[str, Any], **kwargs: Any) -> Branch:
    """The equilibria of ``(K_paper(q) - K_g(q, lam F)) (q - q_c) = lam sum_i J_i(q)^T F_i``, from ``q_c``.

    Args:
        mp: the arm, its points and their ``C*``.
        q_c: the set-point, the unloaded equilibrium (nq,) [rad].
        wrenches: the unit load ``F_i`` (world wrenches, as :func:`geometric_stiffness` takes them).
        kwargs: :func:`follow_branch`'s options.

    Chen and Kao's correction evaluated at the equilibrium itself, with the set-point kept at ``q_c``
    (module docstring): the tangent compliance along it is ``C*``, but on the paper arm under a load
    along ``-y`` the branch folds near 6.5 N and no equilibrium near ``q_c`` exists beyond.
    ``dR/dx`` is a central difference (``K_paper`` has no analytic derivative here).
    """
    q_c = mp.robot.check_q(q_c, "q_c")
    W = stacked_wrenches(mp, wrenches)

    def residual(x: np.ndarray) -> np.ndarray:
        q, lam = x[:-1], x[-1]
        K, reason = mp.stiffness(q)
        if K is None:
            raise InputError(f"the branch reaches a configuration without a joint stiffness: {reason}")
        out: np.ndarray = (K - lam * geometric_stiffness(mp, q, W)) @ (q - q_c) - lam * load_torque(mp, q, W)
        return out

    def jacobian(x: np.ndarray, h: float = 1e-7) -> np.ndarray:
        return np.column_stack([(residual(x + h * e) - residual(x - h * e)) / (2 * h) for e in np.eye(x.size)])

    return follow_branch(residual, jacobian, q_c, **kwargs)


def fold_of(branch: Branch) -> tuple[float, int] | None:
    """``(load, k)`` of the branch's first fold, or None: ``k`` the last point before ``det(dR/dq)`` changes sign.

    The load is the vertex of the parabola through the largest load along the branch and its two
    neighbours (the branch's points are evenly spaced in arclength), so it errs by ``O(ds^3)``.
    """
    change = np.flatnonzero(branch.det_sign[1:] != branch.det_sign[:-1])
    if change.size == 0:
        return None
    k = int(change[0])
    top = int(np.argmax(branch.load[: k + 2]))
    if 0 < top < branch.load.size - 1:
        a, b, c = branch.load[top - 1 : top + 2]
        curv = a - 2 * b + c
        peak = b - (c - a) ** 2 / (8 * curv) if curv < 0 else b
    else:
        peak = float(branch.load[top])
    return float(peak), k
