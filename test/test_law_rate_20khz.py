"""The robust law's 20 kHz params file (the E-727's servo rate): found
by rate, accepted by the benchmark and the margins table, its record's figures."""

import importlib.util
from pathlib import Path

import pytest
import yaml

from pea_stage.analysis import benchmark as bm
from pea_stage.presets import (EXTRA_LAW_RATES_HZ, LAW_RATES_HZ, PresetError, law_gains,
                               law_rates)
from pea_stage.tools.argtypes import control_rate
from pea_stage.tools.law_presets import law_spec, law_specs

ROOT = Path(__file__).resolve().parents[1]
FILE = ROOT / "config" / "controller" / "robust_ntsmc_20khz.yaml"
RECORD = ROOT / "config" / "controller" / "robust_ntsmc_20khz.tuning.yaml"


def _script(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_law_gains_finds_the_20khz_file():
    gains, path = law_gains("robust_ntsmc", 20_000.0)
    assert path.resolve() == FILE.resolve()
    assert gains["discretisation"] == "dynamic"
    assert law_rates("robust_ntsmc") == (*LAW_RATES_HZ, 20_000.0)


def test_a_law_without_a_20khz_file_is_refused_by_name():
    assert law_rates("pid_ff") == LAW_RATES_HZ
    with pytest.raises(PresetError, match="pid_ff.*20000 Hz.*robust_ntsmc also at 20000"):
        law_gains("pid_ff", 20_000.0)


def test_the_benchmark_accepts_the_extra_rates_and_only_the_laws_that_have_them():
    extra = {r for rates in EXTRA_LAW_RATES_HZ.values() for r in rates}
    assert extra == set(bm.EXTRA_RATES_HZ)
    assert control_rate("20000") == 20_000.0
    cases = bm.grid(("robust_ntsmc",), ("realistic",), ("complex",), (20_000.0,))
    assert [c.rate_hz for c in cases] == [20_000.0]
    assert law_spec("robust_ntsmc", 20_000.0).source == "config/controller/robust_ntsmc_20khz.yaml"
    assert list(law_specs(bm.LAWS, (20_000.0, 10_000.0))) == [
        ("robust_ntsmc", 20_000.0), *((law, 10_000.0) for law in bm.LAWS)]


def test_the_record_meets_the_20khz_targets():
    record = yaml.safe_load(RECORD.read_text())
    assert record["law"] == "robust_ntsmc" and record["rate_hz"] == 20_000.0
    tuning = record["tuning"]
    assert tuning["stable_on_every_run"]
    assert tuning["delay_margin_bound_samples"] == 6.0
    assert tuning["delay_margin_samples"] >= 6.0  # 300 µs, as 3 samples at 10 kHz
    assert tuning["start"] in ("config/controller/robust_ntsmc_10khz.yaml",
                               "config/controller/robust_ntsmc_20khz.yaml")  # a longer search
    assert tuning["per_stage_rmse_pct"]["realistic"] <= 0.002


def test_bench_fastloop_takes_the_rates_law_file_and_spin():
    bench = _script("bench_fastloop")
    assert bench.law_file(20_000.0).name == "robust_ntsmc_20khz.yaml"
    assert bench.law_file(10_000.0).name == "robust_ntsmc_10khz.yaml"
    assert bench.law_file(5_000.0).name == "robust_ntsmc_10khz.yaml"  # no file: 10 kHz's
    params = bench.stage_parameters(1.0, 20_000.0, 0)
    assert params["rate_hz"] == 20_000.0 and params["spin_us"] == 35.0
    assert bench.stage_parameters(1.0, 10_000.0, 0)["spin_us"] == 50.0
    assert bench.stage_parameters(1.0, 20_000.0, 0, spin_us=20.0)["spin_us"] == 20.0
    figures = {"target_rate_hz": 20_000.0, "achieved_rate_hz": 20_000.0,
               "lateness_p99_us": 1.0, "bare_lateness_p99_us": 1.0, "latency_p99_us": 1.0,
               "rmse_pct": 0.0019, "offline_rmse_pct": 0.0021, "recorded_samples": 1,
               "samples": 1}
    verdicts = dict(bench.checks(figures))
    assert verdicts["RMSE <= 0.002 % offline and in the loop (the rate's target)"] is False
    assert len(bench.checks(figures | {"target_rate_hz": 10_000.0})) == len(verdicts) - 1
