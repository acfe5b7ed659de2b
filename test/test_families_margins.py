"""The margins over a family's draw (analysis.margins_report's family part and
``benchmark monte-carlo --family ... --margins``)."""

from __future__ import annotations

import json
import math

import pytest

from pea_stage.analysis import benchmark as bm
from pea_stage.analysis import families
from pea_stage.analysis import margins_report as mr
from pea_stage.core import margins as mg
from pea_stage.core.model import StageModel
from pea_stage.tools import benchmark as tool
from pea_stage.tools import law_presets


def _row(plant, stable, gm, pm, dm, delay=0.0):
    return dict(plant=plant, law="x", rate_hz=1e4, stable=stable, gain_margin_db=gm,
                phase_margin_deg=pm, delay_margin_samples=dm, reason=None,
                delay_tolerated_samples=None if dm is None or not stable else delay + dm)


def test_the_distribution_ranks_an_unstable_loop_under_every_margin():
    rows = [_row(i, True, 6.0 + i, 40.0 + i, 2.0 + i) for i in range(20)]
    dist = mr.family_margin_distribution(rows)["x"]
    assert dist["unstable"] == 0 and dist["delay_margin_samples"]["min"] == 2.0
    assert dist["delay_margin_samples"]["p50"] == pytest.approx(11.5)
    assert dist["delay_margin_samples"]["p5"] == pytest.approx(2.95)
    rows[0] = _row(0, False, 1.0, 5.0, 0.1)
    dist = mr.family_margin_distribution(rows)["x"]
    assert dist["unstable"] == 1 and dist["phase_margin_deg"]["min"] == -math.inf
    assert dist["phase_margin_deg"]["p5"] == -math.inf  # between the unstable one and the next
    assert dist["phase_margin_deg"]["p50"] == pytest.approx(49.5)
    rows[5] = _row(5, True, None, 45.0, 5.0)  # no phase crossover: an infinite gain margin
    dist = mr.family_margin_distribution(rows)["x"]
    assert dist["gain_margin_db"]["p95"] == 25.0  # next to ∞: the finite one
    assert mr.family_margin_distribution([rows[5]])["x"]["gain_margin_db"]["p50"] == math.inf
    table = mr.family_margins_table(mr.family_margin_distribution(rows))
    assert "| x | 1/20 | unstable / unstable /" in table
    assert json.dumps(mr.json_safe(dist))  # no bare infinities


def test_the_rows_are_the_per_plant_margins_of_the_law_told_nothing():
    family = families.load_family("piezo_flexure_10khz")
    plants = families.draw_family(family, 2, seed=3)
    spec = law_presets.law_spec("irc_pi", 10_000.0)
    rows = mr.family_margin_rows(mr.FamilyMarginsTask(spec, tuple((p.index, p.config)
                                                                  for p in plants)))
    assert [r["plant"] for r in rows] == [0, 1]
    law, _ = bm.build_law(spec)
    for plant, row in zip(plants, rows):
        direct = mg.margins(law, plant.config, StageModel(), period=1e-4, name="irc_pi")
        assert row["delay_margin_samples"] == pytest.approx(direct.delay_margin_samples)
        assert row["delay_tolerated_samples"] == pytest.approx(
            plant.config.sensor.delay_samples + direct.delay_margin_samples)
    sign = mr.family_margin_rows(mr.FamilyMarginsTask(law_presets.law_spec("sign_smc", 1e4),
                                                      ((0, plants[0].config),)))
    assert sign[0]["stable"] is None and "relay" in sign[0]["reason"]
    assert "reason" in mr.family_margin_distribution(sign)["sign_smc"]


def test_the_command_writes_the_margins_table(tmp_path, capsys):
    out = tmp_path / "m"
    assert tool.main(["monte-carlo", "2", "--family", "piezo_flexure_10khz", "--seed", "1",
                      "--complex-duration", "1.2", "--step-duration", "0.1", "--laws",
                      "irc_pi", "--margins", "--no-plots", "--out-dir", str(out)]) == 0
    document = json.loads((out / "monte_carlo.json").read_text())
    assert document["header"]["margins"] is True
    assert len(document["margins"]["rows"]) == 2
    assert document["margins"]["distribution"]["irc_pi"]["n"] == 2
    assert "### Margins over the draw" in (out / "monte_carlo.md").read_text()
    assert "delay tolerated" in capsys.readouterr().out


def test_margins_without_a_family_exit_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        tool.main(["monte-carlo", "2", "--margins", "--out-dir", str(tmp_path / "x")])
    assert stop.value.code == 2
    assert "expected --family NAME with it" in capsys.readouterr().err
