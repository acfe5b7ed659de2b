"""The run report's page of one benchmark case simulated offline (benchmark case
--html) and the Monte Carlo page (benchmark monte-carlo --html): issue 35, point 5."""

import json
import re

import pytest

from pea_stage.analysis import benchmark as bm
from pea_stage.analysis import monte_carlo as mc
from pea_stage.stages import load_stage
from pea_stage.tools import benchmark
from pea_stage.tools.law_presets import law_spec


def _cells(page: str) -> dict[str, float]:
    return {k: float(v) for k, v in re.findall(r'data-key="([^"]+)" data-value="([^"]+)"', page)}


def test_case_page_has_the_case_and_the_benchmark_rmse(tmp_path, capsys):
    out = tmp_path / "case.html"
    argv = ["case", "--law", "robust_ntsmc", "--stage", "realistic", "--reference", "complex",
            "--rate", "10000", "--complex-duration", "1.2", "--html", str(out)]
    assert benchmark.main(argv) == 0
    page = out.read_text(encoding="utf-8")
    what = page[page.index("what ran"):page.index("</table>", page.index("what ran"))]
    assert "<td>law</td><td>robust_ntsmc</td>" in what
    assert "<td>plant</td><td>stage realistic (backend sim)</td>" in what
    assert "<td>rate</td><td>10000 Hz</td>" in what
    assert "<td>experiment</td><td>complex</td>" in what
    case = bm.Case("robust_ntsmc", "realistic", "complex", 10_000.0)
    row = bm.run_case(case, load_stage("realistic"), law_spec("robust_ntsmc", 10_000.0),
                      bm.Settings(complex_duration_s=1.2)).row
    assert _cells(page)["windows.steady.rmse_pct"] == pytest.approx(row["rmse_pct"], rel=1e-9)
    assert f"steady-state RMSE {row['rmse_pct']:.4g} % of p-p" in page
    assert "data:image/png;base64," in page


def test_monte_carlo_page_table_is_the_results_percentiles(tmp_path, capsys):
    out = tmp_path / "mc.html"
    argv = ["monte-carlo", "4", "--stage", "realistic", "--seed", "7", "--laws", "robust_ntsmc",
            "pid_ff", "--references", "complex", "--complex-duration", "1.2", "--no-plots",
            "--out-dir", str(tmp_path), "--html", str(out)]
    assert benchmark.main(argv) == 0
    page = out.read_text(encoding="utf-8")
    document = json.loads((tmp_path / "monte_carlo.json").read_text())
    cells = _cells(page)
    for law in ("robust_ntsmc", "pid_ff"):
        rows = [r for r in document["rows"] if r["law"] == law and r["reference"] == "complex"]
        assert len(rows) == 4
        values = [r["rmse_pct"] if r["stable"] else None for r in rows]
        expected = {"p50": mc.percentile(values, 50), "p95": mc.percentile(values, 95),
                    "worst": max(values) if None not in values else None}
        for key, value in expected.items():
            shown = cells.get(f"{law}.complex.{key}")
            assert shown == (None if value is None else pytest.approx(value, rel=1e-12))
            assert document["distributions"][law]["complex"]["rmse_pct"][key] == \
                (None if value is None else pytest.approx(value, rel=1e-12))
    assert page.count("data:image/png;base64,") == 1  # the ECDF of complex
    assert "4 plants around realistic" in page
