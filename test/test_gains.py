import dataclasses
import math

import pytest

from pea_stage.core.errors import ParameterError
from pea_stage.core.gains import FINITE_TIME, THESIS, NtsmcGains, design_report, reaching_time_bound
from pea_stage.presets import PresetError, preset_gains


def _with(**changes):
    values = THESIS.as_dict() | changes
    return NtsmcGains(**values)


def test_presets_are_valid_and_match_the_yaml_files():
    assert preset_gains("thesis") == THESIS
    assert preset_gains("finite_time") == FINITE_TIME


def test_design_report():
    assert design_report(THESIS)["finite_time"] is False  # N = 7/6 > 1
    assert design_report(FINITE_TIME)["finite_time"] is True
    assert THESIS.rho3 == pytest.approx(8.0)
    rho1 = 1.0 * math.sqrt(2) ** (7 / 8 + 1)
    rho2 = 1.0 * math.sqrt(2) ** (9 / 8 + 1)
    assert reaching_time_bound(THESIS) == pytest.approx(math.pi * 8 / math.sqrt(rho1 * rho2))


@pytest.mark.parametrize(
    ("change", "pattern"),
    [
        ({"c1": 0.0}, r"c1 = 0.0 is invalid: allowed > 0"),
        ({"k2": -1.0}, r"k2 = -1.0 is invalid: allowed > 0"),
        ({"alpha1": 2.5, "alpha2": 1.0}, r"alpha1 = 2.5 is invalid: allowed 0 < alpha1 < 2"),
        ({"alpha2": 1.2}, r"alpha2 = 1.2 is invalid: allowed alpha1/\(2 - alpha1\) = 1.4"),
        ({"beta1": 1.2}, r"beta1 = 1.2 is invalid: allowed 0 < beta1 < 1"),
        ({"beta2": 1.5}, r"beta2 = 1.5 is invalid: allowed 1 \+ 1/rho3 = 2 - beta1 = 1.125"),
        ({"eta2": -0.1}, r"eta2 = -0.1 is invalid: allowed >= 0"),
        ({"c2": float("inf")}, r"c2 = inf is invalid: allowed a finite number"),
    ],
)
def test_invalid_gains_name_parameter_value_and_range(change, pattern):
    with pytest.raises(ParameterError, match=pattern) as info:
        _with(**change)
    assert info.value.name in change


def test_from_mapping_rejects_missing_unknown_and_non_numbers():
    values = THESIS.as_dict()
    del values["k1"]
    with pytest.raises(ParameterError, match="k1"):
        NtsmcGains.from_mapping(values)
    with pytest.raises(ParameterError, match="gamma"):
        NtsmcGains.from_mapping(THESIS.as_dict() | {"gamma": 1.0})
    with pytest.raises(ParameterError, match="c1 = 'six'"):
        NtsmcGains.from_mapping(THESIS.as_dict() | {"c1": "six"})
    # a YAML integer for a double gain is accepted
    assert NtsmcGains.from_mapping(THESIS.as_dict() | {"c1": 6}).c1 == 6.0


def test_bad_preset_file_names_the_file_and_gain(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("controller:\n  ros__parameters:\n    ntsmc: {c1: -6.0, c2: 6.0, alpha1: 1.1666666666666667,"
                   " alpha2: 1.4, k1: 1.0, k2: 1.0, beta1: 0.875, beta2: 1.125, eta2: 0.2}\n")
    with pytest.raises(PresetError, match=r"bad.yaml: ntsmc.c1 = -6.0 is invalid"):
        preset_gains(str(bad))
    with pytest.raises(PresetError, match="no preset 'missing'"):
        preset_gains("missing")
    broken = tmp_path / "broken.yaml"
    broken.write_text("controller: [\n")
    with pytest.raises(PresetError, match="cannot read preset"):
        preset_gains(str(broken))


def test_gains_are_immutable():
    with pytest.raises(dataclasses.FrozenInstanceError):
        THESIS.c1 = 1.0  # type: ignore[misc]
