"""Parameters declared once (docs/decisions/parameters.md): every declared range is enforced,
with a message naming the field and its unit, and a scenario file names the file and the key."""

import copy
import dataclasses
import math
import re
from pathlib import Path
from typing import Optional

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed

from drake_pio._validation import VECTOR, check_fields, param, parameter_table
from drake_pio.builders.demo import PIObserverDemo
from drake_pio.scenarios.base import load_scenario
from drake_pio.systems.beam import BeamParameters, ContactParameters
from drake_pio.systems.flexible_joint_arm import FlexibleJointArmParameters
from drake_pio.systems.hydraulic import (EndStopParameters, FrictionParameters,
                                         HydraulicCylinderParameters, PassiveCylinderParameters,
                                         ResetRules, VirtualSensorDesign, simplified_parameters)
from drake_pio.systems.spring_chain import SpringChainDisturbances, SpringChainParameters

DECISIONS = Path(__file__).resolve().parents[1] / "docs" / "decisions" / "parameters.md"

#: One valid instance of every migrated parameter dataclass, and the prefix its messages carry.
INSTANCES = {
    "PIObserverDemo": (PIObserverDemo, ""),
    "BeamParameters": (BeamParameters, "BeamParameters."),
    "ContactParameters": (ContactParameters, "ContactParameters."),
    "FlexibleJointArmParameters": (FlexibleJointArmParameters, "FlexibleJointArmParameters."),
    "SpringChainParameters": (SpringChainParameters, "SpringChainParameters."),
    "SpringChainDisturbances": (SpringChainDisturbances, "SpringChainDisturbances."),
    "HydraulicCylinderParameters": (HydraulicCylinderParameters, "HydraulicCylinderParameters."),
    "FrictionParameters": (FrictionParameters, "FrictionParameters."),
    "PassiveCylinderParameters": (PassiveCylinderParameters, "PassiveCylinderParameters."),
    "EndStopParameters": (EndStopParameters, "EndStopParameters."),
    "SimplifiedCylinderParameters": (simplified_parameters, "SimplifiedCylinderParameters."),
    "VirtualSensorDesign": (VirtualSensorDesign, "VirtualSensorDesign."),
    "ResetRules": (ResetRules, "ResetRules."),
}


def _just_outside(check, default):
    """Values one step outside each declared bound (the bound itself for an open end)."""
    kind, low, high = check["kind"], check["low"], check["high"]
    out = []
    for bound, is_open, away in ((low, check["low_open"], -math.inf), (high, check["high_open"], math.inf)):
        if bound is None:
            continue
        if kind is int:
            bad = bound - 1 if away < 0 else bound + 1
        else:
            bad = float(bound) if is_open else float(np.nextafter(bound, away))
        if kind == VECTOR:
            vec = list(default)
            vec[1] = bad
            bad = vec
        out.append(bad)
    return out


def _range_cases():
    cases = []
    for label, (make, prefix) in INSTANCES.items():
        obj = make()
        for f in dataclasses.fields(obj):
            check = f.metadata.get("check")
            if check is None:
                continue
            for bad in _just_outside(check, getattr(obj, f.name)):
                cases.append(pytest.param(label, f.name, bad, id=f"{label}.{f.name}={bad!r}"))
    return cases


RANGE_CASES = _range_cases()


def test_every_migrated_dataclass_declares_ranges():
    """The parametrized range test below covers every class (a class without a range would
    silently drop out of it)."""
    covered = {c.values[0] for c in RANGE_CASES}
    assert covered == set(INSTANCES) - {"SpringChainDisturbances"}  # any finite force is valid
    assert len(RANGE_CASES) >= 50


@pytest.mark.parametrize("label", sorted(INSTANCES))
def test_defaults_are_valid_and_unchanged_by_validation(label):
    make, _ = INSTANCES[label]
    obj = make()
    before = copy.deepcopy(obj)     # field-wise equality (SimulatorSettings compares by value)
    assert obj.validate() is obj
    assert obj == before


@pytest.mark.parametrize("label, name, bad", RANGE_CASES)
def test_a_value_just_outside_its_range_is_refused_naming_field_and_unit(label, name, bad):
    make, prefix = INSTANCES[label]
    obj = dataclasses.replace(make(), **{name: bad})
    unit = dataclasses.fields(obj)[[f.name for f in dataclasses.fields(obj)].index(name)].metadata["unit"]
    with pytest.raises(ValueError) as info:
        obj.validate()
    message = str(info.value)
    assert message.startswith(f"{prefix}{name} must be "), message
    if unit not in ("", "-"):
        assert unit in message, message


@pytest.mark.parametrize("obj, exc, match", [
    (ResetRules(enabled=1), TypeError, "ResetRules.enabled must be a bool, got int 1"),
    (ResetRules(persistence_samples=2.0), TypeError, "ResetRules.persistence_samples must be an integer"),
    (BeamParameters(n_elements=True), TypeError, "BeamParameters.n_elements must be an integer"),
    (FlexibleJointArmParameters(link_mass="0.2"), TypeError,
     "FlexibleJointArmParameters.link_mass must be a real number, got str"),
    (SpringChainDisturbances(d2_frequency=float("nan")), ValueError,
     "SpringChainDisturbances.d2_frequency must be in"),
    (VirtualSensorDesign(state_weights=[1.0, 2.0]), ValueError,
     "VirtualSensorDesign.state_weights must have 3 entries"),
    (PIObserverDemo(luenberger_shape="slow"), ValueError, "luenberger_shape must be one of"),
    (PIObserverDemo(luenberger_shape=3), TypeError, "luenberger_shape must be a str"),
])
def test_kinds_are_checked(obj, exc, match):
    with pytest.raises(exc, match=re.escape(match)):
        obj.validate()


def test_cross_field_checks_stay():
    with pytest.raises(ValueError, match="tank_pressure must be below supply_pressure"):
        HydraulicCylinderParameters(tank_pressure=9e6).validate()
    with pytest.raises(ValueError, match="supply_pressure must not exceed max_pressure"):
        HydraulicCylinderParameters(supply_pressure=4e7).validate()
    with pytest.raises(ValueError, match="near_position must be below far_position"):
        ResetRules(near_position=0.6).validate()


def test_nested_dataclass_is_walked_and_its_validate_runs():
    c = PIObserverDemo()
    c.simulator.duration = -1.0
    with pytest.raises(ValueError, match=re.escape("simulator.duration must be in (0, inf]")):
        c.validate()
    c = PIObserverDemo()
    c.simulator.config.integration_scheme = "no_such_scheme"   # SimulatorSettings.validate()
    with pytest.raises(ValueError, match="simulator.config.integration_scheme must be one of"):
        c.validate()


@pytest.mark.parametrize("mass", ["-1.0", "0.0", "-1", "0"])
def test_demo_scenario_mass_refused_at_load_naming_file_and_field(tmp_path, mass):
    path = tmp_path / "demo_bad_mass.yaml"
    path.write_text(f"kind: pi_observer_demo\nmass: {mass}\nsimulator: {{duration: 3.0}}\n")
    with pytest.raises(ValueError) as info:
        load_scenario(path)
    message = str(info.value)
    assert message.startswith(f"scenario file {path}: mass must be in (0, inf] kg, got "), message


def test_demo_scenario_loads_when_valid(tmp_path):
    path = tmp_path / "demo_ok.yaml"
    path.write_text("kind: pi_observer_demo\nmass: 2.0\n")
    kind, config = load_scenario(path)
    assert kind == "pi_observer_demo" and config.mass == 2.0


@dataclasses.dataclass
class _WithOptional:
    """A field that may be absent: ``None`` (YAML ``null``) is accepted, a value is checked."""

    gap: Optional[float] = param(None, "m", "assumed", low=0.0)
    gains: list = param([1.0, 2.0], "-", "assumed", kind=VECTOR, low=0.0, high=10.0, high_open=True)


def test_optional_field_and_yaml_null():
    loaded = yaml_load_typed(schema=_WithOptional, data="gap: null\n")
    assert loaded.gap is None and check_fields(loaded) is loaded
    loaded = yaml_load_typed(schema=_WithOptional, data="gap: 0.5\n")
    assert loaded.gap == 0.5 and check_fields(loaded) is loaded
    with pytest.raises(ValueError, match=re.escape("gap must be in [0, inf] m, got -0.5")):
        check_fields(_WithOptional(gap=-0.5))
    with pytest.raises(ValueError, match=re.escape("gains must be in [0, 10) in every entry, got "
                                                   "[1.0, 10.0] (entry 1)")):
        check_fields(_WithOptional(gains=[1.0, 10.0]))
    a, b = _WithOptional(), _WithOptional()
    assert a.gains == [1.0, 2.0] and a.gains is not b.gains    # a list default is a factory


def test_check_fields_refuses_a_non_dataclass():
    with pytest.raises(TypeError, match="expected a dataclass instance, got dict"):
        check_fields({"mass": 1.0})
    with pytest.raises(TypeError, match="expected a dataclass instance, got type"):
        check_fields(BeamParameters)
    with pytest.raises(ValueError, match="param: kind must be one of"):
        param(1.0, "m", "assumed", kind=complex)


def test_arm_table_matches_thesis_table_3_1_and_the_decision_record():
    rows = parameter_table(FlexibleJointArmParameters)
    assert [(r[0], float(r[1]), r[2], r[4]) for r in rows] == [
        ("link_mass", 0.2, "kg", "Table 3.1 M"),
        ("gravity", 9.81, "m/s^2", "Table 3.1 g"),
        ("center_of_mass", 0.02, "m", "Table 3.1 L"),
        ("link_inertia", 1.35e-4, "kg*m^2", "Table 3.1 I"),
        ("rotor_inertia", 2.16e-3, "kg*m^2", "Table 3.1 J"),
        ("stiffness", 7.47, "N*m/rad", "Table 3.1 k"),
    ]
    assert rows[0][3] == "(0, inf]" and rows[1][3] == "[0, inf]"
    text = DECISIONS.read_text()
    for r in rows:
        line = "| " + " | ".join(r[:5]) + " |"
        assert line in text, f"{line} missing from {DECISIONS}"


def test_parameter_table_shows_required_fields_and_kinds():
    rows = {r[0]: r for r in parameter_table(type(simplified_parameters()))}
    assert rows["mass"][1] == "required" and rows["pressure_unit"][1] == "100000"
    rows = {r[0]: r for r in parameter_table(ResetRules)}
    assert rows["persistence_samples"][3] == "integer [1, inf]"
    assert rows["enabled"][3] == "bool"
    rows = {r[0]: r for r in parameter_table(VirtualSensorDesign)}
    assert rows["state_weights"][3] == "3 entries, each [0, inf]"
    assert rows["state_weights"][5] == "[v, p_A, p_B]"
