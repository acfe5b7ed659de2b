"""characterize: open-loop hysteresis loop and creep of a stage preset."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from pea_stage.core.stage.openloop import loop_width
from pea_stage.tools.characterize import main

ROOT = Path(__file__).resolve().parents[1]


def _png(path: Path) -> np.ndarray:
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    image = imread(path)
    assert image.shape[0] > 300 and image.shape[1] > 500
    assert np.std(image[..., :3]) > 0.05  # something is drawn
    return image


def test_realistic_figures_files_and_json(tmp_path, capsys):
    status = main(["--stage", "realistic", "--out-dir", str(tmp_path), "--quick", "--check"])
    out = capsys.readouterr().out
    assert status == 0, out
    figures = json.loads((tmp_path / "characterize.json").read_text())
    loop, creep = figures["loop"], figures["creep"]
    # the required figures on `realistic`
    assert 10.0 <= loop["width_pct"] <= 15.0
    assert 1.0 <= creep["per_decade_pct"] <= 2.0
    assert figures["checks"]["loop_width_pct"]["ok"] and figures["checks"]["creep_per_decade_pct"]["ok"]
    # the loop spans the 0–100 µm range within the drive's limits
    assert loop["position_low_um"] == pytest.approx(0.0, abs=0.05)
    assert loop["position_high_um"] == pytest.approx(100.0, abs=0.05)
    assert -4.0 <= loop["u_low_v"] < 0.0 < loop["u_high_v"] <= 20.0
    assert loop["chord_gain_um_per_v"] == pytest.approx(loop["nominal_gain_um_per_v"], rel=0.02)
    # the JSON's curves give the printed figures back
    u, y = np.array(figures["curves"]["loop_u_v"]), np.array(figures["curves"]["loop_position_um"])
    assert loop_width(u, y) == pytest.approx(loop["width_um"], abs=0.05)
    assert np.ptp(y) == pytest.approx(loop["range_um"], abs=0.05)
    t = np.array(figures["curves"]["creep_t_s"])
    yc = np.array(figures["curves"]["creep_position_um"])
    late = yc[np.argmin(abs(t - 10.0))] / creep["position_at_t0_um"] - 1
    assert late == pytest.approx(creep["per_decade_pct"] / 100 * 2, abs=0.002)  # 2 decades
    # the printed summary and the files
    assert f"loop width {loop['width_um']:.3f} µm = {loop['width_pct']:.2f} % of the range" in out
    assert f"{creep['per_decade_pct']:.3f} % per decade" in out
    assert figures["files"] == {"loop": str(tmp_path / "loop.png"),
                                "creep": str(tmp_path / "creep.png")}
    _png(tmp_path / "loop.png")
    _png(tmp_path / "creep.png")


def test_nominal_has_no_loop_and_no_creep_and_fails_the_check(tmp_path, capsys):
    status = main(["--stage", "nominal", "--out-dir", str(tmp_path), "--quick", "--check",
                   "--waveform", "sine"])
    out = capsys.readouterr().out
    assert status == 1
    figures = json.loads((tmp_path / "characterize.json").read_text())
    assert figures["loop"]["width_pct"] < 0.2
    assert abs(figures["creep"]["per_decade_pct"]) < 0.01
    assert figures["loop"]["u_low_v"] == pytest.approx(0.0, abs=0.01)
    assert "OUTSIDE" in out


def test_bad_stage_and_unreachable_range_exit_2(tmp_path, capsys):
    assert main(["--stage", "no_such_stage", "--out-dir", str(tmp_path)]) == 2
    assert "characterize: unknown stage 'no_such_stage'" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("hysteresis: {A: -1}\n")
    assert main(["--stage", str(bad), "--out-dir", str(tmp_path)]) == 2
    assert "hysteresis.A: expected a finite number > 0, found -1" in capsys.readouterr().err
    # 0–200 µm needs more than the amplifier's 20 V
    assert main(["--stage", "realistic", "--out-dir", str(tmp_path), "--quick",
                 "--range-um", "0", "200"]) == 2
    assert "within the drive's limits (-4.0, 20.0) V" in capsys.readouterr().err
    assert not (tmp_path / "characterize.json").exists()


def test_runs_as_a_module_from_the_source_tree(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "pea_stage.tools.characterize", "--stage", "realistic_delay",
         "--out-dir", str(tmp_path), "--quick", "--waveform", "sine"],
        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert "realistic_delay" in result.stdout and "% per decade" in result.stdout
    assert (tmp_path / "loop.png").is_file() and (tmp_path / "creep.png").is_file()
