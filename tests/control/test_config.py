"""ControllerConfig (control/config.py): validated once, from a mapping, and the check of keywords."""

from __future__ import annotations

import numpy as np
import pytest

from multipoint_ctrl import ControllerConfig, EnergyTank
from multipoint_ctrl.control.config import checked_keywords
from multipoint_ctrl.errors import InputError, UnknownOptionError


def test_defaults_and_a_readable_repr():
    cfg = ControllerConfig()
    assert (cfg.gains, cfg.damping, cfg.damping_ratio, cfg.period, cfg.energy_tank) == (
        "desired",
        None,
        None,
        None,
        None,
    )
    assert repr(cfg) == "ControllerConfig(gains='desired')"
    cfg = ControllerConfig(gains="measured", damping=2, period=1e-3, energy_tank=0.5)
    assert repr(cfg) == (
        "ControllerConfig(gains='measured', damping=2.0, period=0.001, "
        "energy_tank=EnergyTank(capacity=0.5, initial=0.5))"
    )


def test_values_are_kept_normalised_comparable_and_hashable():
    a = ControllerConfig(damping=np.array([1.0, 2.0]), torque_limit=[3, 4], period=1e-3, torque_rate_limit=1000)
    b = ControllerConfig(damping=(1.0, 2.0), torque_limit=(3.0, 4.0), period=0.001, torque_rate_limit=1000.0)
    assert a == b and hash(a) == hash(b)
    assert a.damping == (1.0, 2.0) and a.torque_limit == (3.0, 4.0) and a.torque_rate_limit == 1000.0
    assert ControllerConfig(damping=np.eye(2)).damping == ((1.0, 0.0), (0.0, 1.0))
    assert ControllerConfig(period=1e-3, energy_tank=2).energy_tank == EnergyTank(2.0)
    with pytest.raises(AttributeError):
        a.gains = "fixed"  # frozen


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(gains="sometimes"), "gains: expected one of 'desired', 'measured', 'fixed', got 'sometimes'"),
        (dict(gains="every_step"), "gains: expected one of .* got 'every_step' .*no longer accepted.*\"measured\""),
        (dict(damping=-1.0), r"damping: expected a non-negative finite number \[N m s/rad\], got -1.0"),
        (
            dict(damping=[1.0, -1.0]),
            r"damping: expected non-negative diagonal entries \[N m s/rad\], got \[1.0, -1.0\]",
        ),
        (dict(damping=np.triu(np.ones((3, 3)))), "damping: expected a symmetric matrix, got max"),
        (dict(damping=-np.eye(3)), "damping: expected a symmetric positive semidefinite matrix, got smallest"),
        (dict(damping=np.ones((2, 3))), r"damping: expected a number, a vector .* got shape \(2, 3\)"),
        (dict(damping="lots"), "damping: expected"),
        (dict(damping=1.0, damping_ratio=0.7), "damping, damping_ratio: expected at most one of them, got both"),
        (dict(damping_ratio=0.0), "damping_ratio: expected a positive finite number, got 0.0"),
        (dict(gravity_compensation="yes"), "gravity_compensation: expected True or False, got 'yes'"),
        (dict(period=-1e-3), "period: expected a positive finite number, got -0.001"),
        (dict(period=np.inf), "period: expected a positive finite number, got inf"),
        (
            dict(torque_limit="effort"),
            "torque_limit: expected None, \"urdf\" or per-joint limits \\[N m\\], got 'effort'",
        ),
        (dict(torque_limit=[1.0, 0.0]), r"torque_limit: expected positive finite limits \[N m\], got \[1.0, 0.0\]"),
        (dict(torque_limit=np.ones((2, 2))), r"torque_limit: expected a number or one limit per joint .* \(2, 2\)"),
        (dict(period=1e-3, torque_rate_limit="urdf"), "torque_rate_limit: expected None or per-joint limits"),
        (dict(period=1e-3, torque_rate_limit=-5.0), r"torque_rate_limit: expected positive finite limits \[N m/s\]"),
        (dict(torque_rate_limit=100.0), "period: expected a control period .* with torque_rate_limit .*, got None"),
        (dict(energy_tank=1.0), "period: expected a control period .* with energy_tank .*, got None"),
        (dict(period=1e-3, energy_tank="full"), "energy_tank: expected None, an energy .* got str"),
        (dict(period=1e-3, energy_tank=-1.0), "energy_tank.capacity: expected a non-negative finite energy"),
        (dict(period=1e-3, actuation_low_pass=0.0), "actuation_low_pass: expected a positive finite number, got 0.0"),
        (dict(actuation_low_pass=30.0), "period: expected a control period .* with actuation_low_pass .*, got None"),
        (dict(period=1e-3, actuation_delay=-1), "actuation_delay: expected a whole number of ticks >= 0, got -1"),
        (dict(period=1e-3, actuation_delay=1.5), "actuation_delay: expected a whole number of ticks >= 0, got 1.5"),
        (dict(actuation_delay=1), "period: expected a control period .* with actuation_delay .*, got None"),
        (dict(load="sensor"), "load: expected None, 'port', 'estimated', got 'sensor'"),
        (dict(load="port", gains="measured"), "load: expected gains='desired' .* got gains='measured'"),
        (dict(load="estimated"), "load: expected a period and an energy_tank .* got period=None"),
        (dict(load="estimated", period=1e-3), "load: expected a period and an energy_tank .* energy_tank=None"),
    ],
)
def test_each_bad_option_names_itself_what_was_expected_and_what_came(kwargs, match):
    with pytest.raises(InputError, match=match):
        ControllerConfig(**kwargs)


def test_from_mapping_reads_a_points_file_section():
    cfg = ControllerConfig.from_mapping(
        {"damping": [1, 2, 3], "energy_tank": {"capacity": 2.0, "initial": 0.5}}, base=ControllerConfig(period=1e-3)
    )
    assert cfg.damping == (1.0, 2.0, 3.0) and cfg.period == 1e-3
    assert cfg.energy_tank == EnergyTank(2.0, 0.5)


def test_from_mapping_names_the_closest_field_of_a_misspelt_key():
    with pytest.raises(
        UnknownOptionError, match="controller: .*unknown keyword 'dampng'; did you mean 'damping'"
    ) as info:
        ControllerConfig.from_mapping({"dampng": 1.0})
    assert (info.value.name, info.value.closest) == ("dampng", "damping")
    with pytest.raises(UnknownOptionError, match="did you mean 'capacity'"):
        ControllerConfig.from_mapping({"energy_tank": {"capacty": 1.0}}, base=ControllerConfig(period=1e-3))
    with pytest.raises(InputError, match="my file: expected a table of controller options, got list"):
        ControllerConfig.from_mapping([1], source="my file")  # type: ignore[arg-type]


def test_replace_validates_as_a_new_config():
    cfg = ControllerConfig(damping=2.0)
    assert cfg.replace(gains="fixed") == ControllerConfig(gains="fixed", damping=2.0)
    with pytest.raises(InputError, match="damping, damping_ratio: expected at most one"):
        cfg.replace(damping_ratio=0.5)
    with pytest.raises(UnknownOptionError, match="did you mean 'torque_limit'"):
        cfg.replace(torque_limt=5.0)


def test_checked_keywords_names_the_closest_option_and_sends_config_fields_to_the_config():
    @checked_keywords(config="controller")
    def run(mp, q, *, sample_dt=5e-3, controller=None):
        return controller

    assert run(1, 2, controller="c") == "c"
    with pytest.raises(UnknownOptionError, match="run: .*'sampl_dt'; did you mean 'sample_dt'") as info:
        run(1, 2, sampl_dt=1.0)
    assert isinstance(info.value, TypeError) and isinstance(info.value, ValueError)
    with pytest.raises(
        UnknownOptionError,
        match=r"'damping' is a ControllerConfig field: pass controller=ControllerConfig\(damping=\.\.\.\)",
    ):
        run(1, 2, damping=1.0)
    with pytest.raises(
        UnknownOptionError, match=r"'dampng'; did you mean the ControllerConfig field 'damping'\? pass controller="
    ):
        run(1, 2, dampng=1.0)
    with pytest.raises(UnknownOptionError, match="its options: mp, q, sample_dt, controller"):
        run(1, 2, zzz=1.0)
