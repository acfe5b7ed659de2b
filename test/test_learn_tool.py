"""The `learn` tool: a pass table, a learned file the next run starts from, a file for
another scan refused with exit 2 (and taken over with --fresh), bad arguments exit 2."""

from __future__ import annotations

import json

import numpy as np

from pea_stage.tools import learn


def test_learn_keeps_a_file_and_the_next_run_starts_from_it(tmp_path, capsys):
    path, out = tmp_path / "scan.npz", tmp_path / "run.json"
    assert learn.main(["--triangle", "10", "48", "100", "--passes", "6", "--file", str(path),
                       "--json", str(out)]) == 0
    first = json.loads(out.read_text())
    printed = capsys.readouterr().out
    assert "pass    RMSE %" in printed and f"kept in {path}" in printed
    assert len(first["passes"]) == 6 and path.is_file()
    with np.load(path) as data:
        assert data["learned"].shape == (100,) and np.any(data["learned"] != 0.0)
    assert learn.main(["--triangle", "10", "48", "100", "--passes", "3", "--file", str(path),
                       "--json", str(out)]) == 0
    assert "starting from" in capsys.readouterr().out
    again = json.loads(out.read_text())
    # what was learned applies from the first pass: pass 2 (the law alone before) is better
    assert again["passes"][1]["rmse_pct"] < 0.5 * first["passes"][1]["rmse_pct"]


def test_a_file_of_another_scan_is_refused_unless_fresh(tmp_path, capsys):
    path = tmp_path / "scan.npz"
    assert learn.main(["--triangle", "10", "48", "100", "--passes", "3", "--file",
                       str(path)]) == 0
    capsys.readouterr()
    assert learn.main(["--triangle", "10", "47", "100", "--passes", "3", "--file",
                       str(path)]) == 2
    assert "trajectory" in capsys.readouterr().err
    assert learn.main(["--triangle", "10", "47", "100", "--passes", "3", "--file", str(path),
                       "--fresh"]) == 0


def test_bad_arguments_exit_2(tmp_path, capsys):
    assert learn.main(["--triangle", "10", "48", "100", "--passes", "2",
                       "--file", str(tmp_path / "x.npz")]) == 2
    assert "--passes" in capsys.readouterr().err
    assert learn.main(["--triangle", "10", "48", "100", "--law", "irc_pi",
                       "--file", str(tmp_path / "x.npz")]) == 2
    assert "a law that takes a feedforward" in capsys.readouterr().err
    assert learn.main(["--triangle", "10", "48", "100", "--stage", "no_such_stage",
                       "--file", str(tmp_path / "x.npz")]) == 2
