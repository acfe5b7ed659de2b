"""The generator of config/controller/*.yaml (pea_stage.tools.controller_params)."""

from pathlib import Path

import pytest
import yaml

from pea_stage.core.robust_ntsmc import ROBUST_1KHZ
from pea_stage.tools.controller_params import expected_files, main, parameters

ROOT = Path(__file__).resolve().parents[1]


def test_the_committed_params_files_are_what_the_generator_writes():
    committed = {p.name: p.read_text() for p in (ROOT / "config" / "controller").glob("*.yaml")}
    assert committed == expected_files(ROOT / "config" / "baselines"), \
        "config/controller is stale: run python -m pea_stage.tools.controller_params"


def test_the_baselines_gains_come_from_their_tuned_preset(tmp_path):
    source = ROOT / "config" / "baselines"
    for path in source.glob("*.yaml"):
        (tmp_path / path.name).write_text(path.read_text())
    tuned = yaml.safe_load((source / "irc_pi_1000hz.yaml").read_text())
    tuned["gains"]["ki"] = 1234.5
    (tmp_path / "irc_pi_1000hz.yaml").write_text(yaml.safe_dump(tuned))
    assert parameters("irc_pi", 1000.0, tmp_path)["irc_pi.ki"] == 1234.5
    assert parameters("irc_pi", 1000.0, source)["irc_pi.ki"] == float(
        yaml.safe_load((source / "irc_pi_1000hz.yaml").read_text())["gains"]["ki"])
    # a file for another law or rate is refused, naming both
    (tmp_path / "pid_ff_1000hz.yaml").write_text((source / "pid_ff_10000hz.yaml").read_text())
    with pytest.raises(ValueError, match="expected law pid_ff at 1000 Hz, found law 'pid_ff' "
                                         "at 10000.0 Hz"):
        parameters("pid_ff", 1000.0, tmp_path)


def test_the_robust_files_are_the_tuned_designs_over_the_presets():
    flat = parameters("robust_ntsmc", 1000.0)
    tuned = yaml.safe_load((ROOT / "config" / "robust" / "robust_ntsmc_1000hz.yaml").read_text())
    assert {k[len("robust."):]: v for k, v in flat.items() if k.startswith("robust.")} == \
        {**ROBUST_1KHZ.as_dict(), **tuned["gains"]}
    assert set(tuned["gains"]) < set(ROBUST_1KHZ.as_dict())  # only design fields are tuned
    assert flat["robust.discretisation"] == "quasi_static"


def test_check_mode_reports_a_stale_file_and_writing_fixes_it(tmp_path, capsys):
    assert main(["--out-dir", str(tmp_path), "--check"]) == 1  # nothing there yet
    assert main(["--out-dir", str(tmp_path)]) == 0
    assert main(["--out-dir", str(tmp_path), "--check"]) == 0
    stale = tmp_path / "sign_smc_10khz.yaml"
    stale.write_text(stale.read_text().replace("lam: 6260.29", "lam: 6000.0"))
    assert main(["--out-dir", str(tmp_path), "--check"]) == 1
    assert "sign_smc_10khz.yaml differs from the generator" in capsys.readouterr().err
