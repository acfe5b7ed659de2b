"""The params files of config/controller, the one file of each law's gains at each
rate (pea_stage.tools.controller_params writes and checks them)."""

from pathlib import Path

import pytest
import yaml

from nodes_support import set_gain
from pea_stage.core.errors import ParameterError
from pea_stage.core.robust_ntsmc import ROBUST_1KHZ
from pea_stage.presets import law_gains, read_law_gains
from pea_stage.tools.controller_params import (main, parameters, render_parameters,
                                               tuning_name, write_law_file)

ROOT = Path(__file__).resolve().parents[1]
CONTROLLER = ROOT / "config" / "controller"


def test_the_committed_params_files_pass_the_check(capsys):
    assert main(["--dir", str(CONTROLLER)]) == 0
    assert capsys.readouterr().err == ""


def test_the_check_names_a_bad_file_and_a_missing_record(tmp_path, capsys):
    for path in CONTROLLER.glob("*.yaml"):
        (tmp_path / path.name).write_text(path.read_text())
    bad = tmp_path / "sign_smc_10khz.yaml"
    bad.write_text(set_gain(bad.read_text(), "lam", "-1.0"))
    (tmp_path / tuning_name("irc_pi", 1000.0)).unlink()
    assert main(["--dir", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "sign_smc_10khz.yaml: sign_smc.lam = -1.0" in err
    assert "irc_pi_1khz.yaml: no tuning record irc_pi_1khz.tuning.yaml beside it" in err
    assert "pid_ff" not in err


def test_every_file_has_its_tuning_record_for_the_same_law_and_rate():
    for path in CONTROLLER.glob("*khz.yaml"):
        law, rate = path.stem.rsplit("_", 1)
        rate_hz = {"10khz": 1e4, "1khz": 1e3, "20khz": 2e4}[rate]
        record = yaml.safe_load((CONTROLLER / tuning_name(law, rate_hz)).read_text())
        assert (record["law"], record["rate_hz"]) == (law, rate_hz)
        assert record["tuning"]["budget"] >= 2
        assert record["tuning"]["stable_on_every_run"] == (record["tuning"]["objective"] < 1000)
        assert f"the record: {tuning_name(law, rate_hz)}" in path.read_text()


def test_the_robust_files_hold_every_design_field_the_untuned_ones_the_hand_design():
    gains, _ = law_gains("robust_ntsmc", 1000.0)
    assert set(gains) == set(ROBUST_1KHZ.as_dict())
    assert gains["discretisation"] == "quasi_static"
    for name in ("extended_states", "k1", "k2", "rho3", "eta2"):
        assert gains[name] == getattr(ROBUST_1KHZ, name)


def test_write_law_file_round_trips_and_refuses_an_unknown_gain(tmp_path):
    gains = {"kp": 0.00123456789, "ki": 40.0, "kd": 0.0, "derivative_cutoff_hz": 900.0}
    path = write_law_file(tmp_path, "pid_ff", 1000.0, gains, tuning={"objective": 1.5},
                          note="# a note\n")
    assert path.name == "pid_ff_1khz.yaml"
    assert read_law_gains(path, "pid_ff", 1000.0) == {**gains, "kp": 0.00123457}
    record = (tmp_path / "pid_ff_1khz.tuning.yaml").read_text()
    assert record.startswith("# a note\n") and yaml.safe_load(record)["tuning"] == {"objective": 1.5}
    assert "params-file config/controller/pid_ff_1khz.yaml" in path.read_text()
    with pytest.raises(ParameterError, match="pid_ff.kq"):
        render_parameters("pid_ff", 1000.0, {"kq": 1.0}, source="-", use="-", written_by="-")
    assert parameters("irc_pi", 10_000.0, {"ki": 3})["irc_pi.ki"] == 3.0
    assert parameters("irc_pi", 1000.0)["irc_pi.ki"] == law_gains("irc_pi", 1000.0)[0]["ki"]
