"""ControllerConfig: the controller's options in one frozen, validated object, and the check of keywords.

One home for the options of a compliance controller: the gains mode, the damping (a matrix, or a
damping ratio), gravity compensation, the control period, the torque and torque-rate limits and
the energy tank. Everything that does not need the arm is checked here, once, when the config is
made; what does (the length of a per-joint vector, the URDF's effort limits) is checked when a
controller is built on an arm (:class:`~multipoint_ctrl.control.tick.ComplianceLaw`).

:func:`checked_keywords` guards the functions that take a config (``simulate``, ``build_diagram``,
the Drake controller, the LCM node): a keyword they do not take is an
:class:`~multipoint_ctrl.errors.UnknownOptionError` naming the closest option, and a
ControllerConfig field passed on its own says to put it in the config.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import inspect
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, ParamSpec, TypeVar

import numpy as np

from ..core import validate as V
from ..errors import InputError, UnknownOptionError
from .tank import EnergyTank

__all__ = ["ControllerConfig", "GAINS", "LOADS", "DEFAULT_DAMPING", "checked_keywords", "unknown_option"]

#: The gains modes: ``K_j`` solved at the desired configuration, at the measured one, or at ``q_c`` once.
GAINS = ("desired", "measured", "fixed")

#: Where a load-aware controller takes the points' held wrenches from: an input (a force/torque
#: sensor, a known payload) or the external joint torque the robot estimates.
LOADS = ("port", "estimated")

#: Default joint damping ``B_j = 1.0 I`` [N m s/rad]: the same whatever the stiffness, so that two
#: controllers that differ in ``K_j`` only (multi-point control and its active-stiffness baseline)
#: are compared with the same damping, as the paper does.
DEFAULT_DAMPING = 1.0

#: A per-joint value as the config keeps it: one number for every joint, or one per joint.
PerJoint = float | tuple[float, ...]


@dataclass(frozen=True, repr=False)
class ControllerConfig:
    """The options of a compliance controller, validated when made.

    Args:
        gains: ``"desired"`` (default: ``K_j`` at the desired configuration, ``q_c`` or the desired
            state's ``q``, solved again when it moves), ``"measured"`` (``K_j`` at the measured
            ``q``; use it with an energy tank) or ``"fixed"`` (``K_j(q_c)``, solved once).
        damping: ``B_j`` [N m s/rad]: a non-negative number (``b I``), a vector (its diagonal) or a
            symmetric positive semidefinite matrix; None is :data:`DEFAULT_DAMPING` (or the
            ``damping_ratio``'s design).
        damping_ratio: instead of ``damping``: ``zeta > 0``, ``B_j = modal_damping(K_j, M, zeta)``
            designed where ``K_j`` is solved.
        gravity_compensation: add the model's ``g(q)`` [N m].
        period: the control period [s] of a sampled loop (zero-order hold), or None (continuous).
        torque_limit: None, ``"urdf"`` (the model's effort limits) or positive limits [N m]: one
            number for every joint, or one per joint.
        torque_rate_limit: None or positive limits of the torque's rate [N m/s] (one number or one
            per joint); needs ``period``.
        energy_tank: None, an energy [J] (the tank's initial and largest level) or an
            :class:`~multipoint_ctrl.control.tank.EnergyTank`; needs ``period``.
        actuation_low_pass: the cutoff [Hz] of a first-order filter the robot applies to each torque
            against the last applied one (libfranka's ``lowpassFilter``; drake-franka-driver's
            ``--low_pass_freq``), or None (none); needs ``period``. Only the sampled-loop check uses
            it: the robot filters, not the controller.
        actuation_delay: the ticks between the state a torque is computed from and the tick the
            robot applies it at (0: the next hold; drake-franka-driver: 1); needs ``period`` where
            not 0. Only the sampled-loop check uses it.
        load: None (the paper's law), ``"port"`` or ``"estimated"``: solve the gains for the wrenches
            held at the points (Chen and Kao's correction at the loaded equilibrium,
            :func:`~multipoint_ctrl.kinematics.load.loaded_gains`), so that the tangent compliance
            under the load is ``C*``. ``"port"``: the wrenches come in (the Drake controller's
            ``point_wrenches`` input); ``"estimated"``: from the external joint torque, mapped to the
            points (needs ``period`` and ``energy_tank``: the estimate follows the arm's own motion,
            and the tank pays each change). Needs ``gains="desired"``: the correction rests on gains
            that do not depend on the measured ``q``.

    Vectors and matrices are kept as tuples (the config is hashable and compares by value).

    Raises:
        InputError: a value that is not what its field takes; the message names the field, what
            was expected and what came.
    """

    gains: str = "desired"
    damping: float | tuple[float, ...] | tuple[tuple[float, ...], ...] | None = None
    damping_ratio: float | None = None
    gravity_compensation: bool = False
    period: float | None = None
    torque_limit: str | PerJoint | None = None
    torque_rate_limit: PerJoint | None = None
    energy_tank: EnergyTank | float | None = None
    actuation_low_pass: float | None = None
    actuation_delay: int = 0
    load: str | None = None

    def __post_init__(self) -> None:
        gains = self.gains
        if gains == "every_step":
            raise InputError(
                "gains: expected one of 'desired', 'measured', 'fixed', got 'every_step' (no longer "
                'accepted: it was the name of "measured", the gains solved at the measured configuration)'
            )
        if not isinstance(gains, str) or gains not in GAINS:
            raise InputError(f"gains: expected one of {', '.join(map(repr, GAINS))}, got {gains!r}")
        if self.damping is not None and self.damping_ratio is not None:
            raise InputError(
                f"damping, damping_ratio: expected at most one of them, got both (damping={self.damping!r}, "
                f"damping_ratio={self.damping_ratio!r})"
            )
        set_ = functools.partial(object.__setattr__, self)
        set_("damping", None if self.damping is None else _damping(self.damping))
        if self.damping_ratio is not None:
            set_("damping_ratio", V.positive_scalar(self.damping_ratio, "damping_ratio"))
        if not isinstance(self.gravity_compensation, bool | np.bool_):
            raise InputError(f"gravity_compensation: expected True or False, got {self.gravity_compensation!r}")
        set_("gravity_compensation", bool(self.gravity_compensation))
        if self.period is not None:
            set_("period", V.positive_scalar(self.period, "period"))
        limit = self.torque_limit
        if isinstance(limit, bytes) or (isinstance(limit, str) and limit != "urdf"):
            raise InputError(f'torque_limit: expected None, "urdf" or per-joint limits [N m], got {limit!r}')
        if limit is not None and not isinstance(limit, str):
            set_("torque_limit", _per_joint(limit, "torque_limit", "N m"))
        rate = self.torque_rate_limit
        if isinstance(rate, str | bytes):
            raise InputError(f"torque_rate_limit: expected None or per-joint limits [N m/s], got {rate!r}")
        if rate is not None:
            set_("torque_rate_limit", _per_joint(rate, "torque_rate_limit", "N m/s"))
        tank = self.energy_tank
        if isinstance(tank, Mapping):
            tank = _tank_from_mapping(tank)
        set_("energy_tank", EnergyTank.coerce(tank))
        if self.actuation_low_pass is not None:
            set_("actuation_low_pass", V.positive_scalar(self.actuation_low_pass, "actuation_low_pass"))
        delay = self.actuation_delay
        if isinstance(delay, bool) or not isinstance(delay, int | np.integer) or delay < 0:
            raise InputError(f"actuation_delay: expected a whole number of ticks >= 0, got {delay!r}")
        set_("actuation_delay", int(delay))
        load = self.load
        if load is not None:
            if not isinstance(load, str) or load not in LOADS:
                raise InputError(f"load: expected None, {', '.join(map(repr, LOADS))}, got {load!r}")
            if gains != "desired":
                raise InputError(
                    f"load: expected gains='desired' with a load-aware controller (the correction needs gains that "
                    f"do not depend on the measured q), got gains={gains!r}"
                )
            if load == "estimated" and (self.period is None or self.energy_tank is None):
                raise InputError(
                    "load: expected a period and an energy_tank with load='estimated' (the estimate is taken once "
                    f"per tick and each change of the gains is paid from the tank), got period={self.period!r}, "
                    f"energy_tank={self.energy_tank!r}"
                )
        if self.period is None:
            needs = [
                n for n in ("torque_rate_limit", "energy_tank", "actuation_low_pass") if getattr(self, n) is not None
            ]
            if self.actuation_delay:
                needs.append("actuation_delay")
            if needs:
                raise InputError(
                    f"period: expected a control period [s] with {' and '.join(needs)} (they act once per tick), "
                    "got None"
                )

    # ------------------------------------------------------------------ reading
    @property
    def sampled(self) -> bool:
        """Whether the loop is sampled (a ``period`` is set)."""
        return self.period is not None

    @classmethod
    def fields(cls) -> tuple[str, ...]:
        """The names of the options, in order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_mapping(
        cls, mapping: Mapping[str, Any], *, base: ControllerConfig | None = None, source: str = "controller"
    ) -> ControllerConfig:
        """A config from a mapping of options (a points file's ``[controller]`` table, a YAML section).

        Args:
            mapping: ``{field: value}``; lists are vectors (and lists of lists matrices); ``energy_tank``
                may be a number [J] or a table ``{capacity, initial}``.
            base: the config whose other options are kept; default ``ControllerConfig()``.
            source: how errors name the mapping.

        Raises:
            UnknownOptionError: a key that is not a field (the message names the closest field).
            InputError: a value that is not what its field takes.
        """
        if not isinstance(mapping, Mapping):
            raise InputError(f"{source}: expected a table of controller options, got {type(mapping).__name__}")
        names = cls.fields()
        for key in mapping:
            if key not in names:
                raise unknown_option(source, str(key), names)
        base = cls() if base is None else base
        return dataclasses.replace(base, **dict(mapping))

    def replace(self, **changes: Any) -> ControllerConfig:
        """A copy with ``changes`` (validated as a new config); a misspelt field is an UnknownOptionError."""
        names = self.fields()
        for key in changes:
            if key not in names:
                raise unknown_option("ControllerConfig.replace", key, names)
        return dataclasses.replace(self, **changes)

    def __repr__(self) -> str:
        # the gains mode always, then what differs from the defaults
        given = [
            f"{f.name}={getattr(self, f.name)!r}"
            for f in dataclasses.fields(self)
            if f.name == "gains" or getattr(self, f.name) != f.default
        ]
        return f"ControllerConfig({', '.join(given)})"


def _damping(value: Any) -> float | tuple[float, ...] | tuple[tuple[float, ...], ...]:
    """A damping as the config keeps it: a number, a diagonal or a matrix, checked for any arm size."""
    arr = V.as_float_array(value, "damping")
    if arr.ndim == 0:
        b = float(arr)
        if not math.isfinite(b) or b < 0.0:
            raise InputError(f"damping: expected a non-negative finite number [N m s/rad], got {b!r}")
        return b
    if arr.ndim == 1:
        d = V.vector(arr, "damping")
        if np.any(d < 0.0):
            raise InputError(f"damping: expected non-negative diagonal entries [N m s/rad], got {d.tolist()}")
        return tuple(d.tolist())
    if arr.ndim == 2 and arr.shape[0] == arr.shape[1]:
        B = V.symmetric_psd(arr, "damping", arr.shape[0], definite=False)
        return tuple(tuple(row) for row in B.tolist())
    raise InputError(
        f"damping: expected a number, a vector (the diagonal) or a square matrix [N m s/rad], got shape {arr.shape}"
    )


def _per_joint(value: Any, name: str, unit: str) -> PerJoint:
    arr = V.as_float_array(value, name)
    if arr.ndim > 1:
        raise InputError(f"{name}: expected a number or one limit per joint [{unit}], got shape {arr.shape}")
    if arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise InputError(f"{name}: expected positive finite limits [{unit}], got {arr.tolist()}")
    return float(arr) if arr.ndim == 0 else tuple(arr.tolist())


def _tank_from_mapping(mapping: Mapping[str, Any]) -> EnergyTank:
    names = tuple(f.name for f in dataclasses.fields(EnergyTank))
    for key in mapping:
        if key not in names:
            raise unknown_option("energy_tank", str(key), names)
    return EnergyTank(**dict(mapping))


# ---------------------------------------------------------------------------------- keywords


def unknown_option(
    where: str, name: str, options: Iterable[str], *, config_argument: str | None = None
) -> UnknownOptionError:
    """The error for a keyword ``name`` that ``where`` does not take, naming the closest of ``options``.

    Args:
        where: the function (or mapping) that was given ``name``.
        name: the keyword that came.
        options: what ``where`` takes.
        config_argument: the argument of ``where`` that takes a :class:`ControllerConfig`, if any:
            a config field (or a near miss of one) is then told to go there.
    """
    own = tuple(options)
    fields = ControllerConfig.fields() if config_argument is not None else ()
    close = difflib.get_close_matches(name, own + fields, n=1, cutoff=0.6)
    closest = close[0] if close else None
    head = f"{where}: expected one of its options, got an unknown keyword {name!r}"
    if name in fields:
        hint = (
            f"{name!r} is a ControllerConfig field: pass {config_argument}=ControllerConfig({name}=...) "
            f"(multipoint_ctrl.ControllerConfig)"
        )
        message = f"{where}: expected controller options in one object, got {name}=...; {hint}"
        return UnknownOptionError(message, where, name, name)
    if closest is not None and closest in fields and closest not in own:
        hint = (
            f"did you mean the ControllerConfig field {closest!r}? pass "
            f"{config_argument}=ControllerConfig({closest}=...)"
        )
    elif closest is not None:
        hint = f"did you mean {closest!r}?"
    else:
        hint = f"its options: {', '.join(own)}"
    return UnknownOptionError(f"{head}; {hint}", where, name, closest)


_P = ParamSpec("_P")
_R = TypeVar("_R")


def checked_keywords(config: str | None = None) -> Callable[[Callable[_P, _R]], Callable[_P, _R]]:
    """A decorator: the function's keywords are checked before it runs (Python's TypeError suggests nothing).

    Args:
        config: the argument that takes a :class:`ControllerConfig`, if any (the error then says to
            put a config field there).

    A keyword the function does not take raises :func:`unknown_option`'s error; the check is one set
    lookup per keyword given.
    """

    def decorate(func: Callable[_P, _R]) -> Callable[_P, _R]:
        params = inspect.signature(func).parameters
        kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
        names = tuple(n for n, p in params.items() if p.kind in kinds and n != "self")
        accepted = frozenset(names)
        where = func.__qualname__.removesuffix(".__init__")

        @functools.wraps(func)
        def wrapper(*args: _P.args, **kwargs: _P.kwargs) -> _R:
            for key in kwargs:
                if key not in accepted:
                    raise unknown_option(where, key, names, config_argument=config)
            return func(*args, **kwargs)

        return wrapper

    return decorate
