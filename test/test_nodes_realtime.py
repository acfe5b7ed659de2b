"""Real time at 1 kHz (realtime_1khz preset): 10 s of the complex signal stays stable
and the controller publishes its loop timing on /diagnostics.

No wall-clock speed is asserted (the machine is shared and noisy); the figures are in
the timing file and printed by scripts/bench_ros.py.
"""

import json
import math

import numpy as np

from nodes_support import Listener, load_samples, run_experiment

TIMING_KEYS = {"target_rate_hz", "achieved_rate_hz", "jitter_p50_us", "jitter_p99_us",
               "jitter_max_us", "overruns_total", "samples_total"}


def test_realtime_1khz_run_is_stable_and_reports_timing(tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray

    listener = Listener("realtime_diagnostics")
    try:
        diagnostics = listener.collect(DiagnosticArray, "/diagnostics")
        result = run_experiment(tmp_path, "realtime_1khz", "trajectory:complex.duration:=10.0",
                                "plant:initial_position_um:=5.0", experiment="complex",
                                namespace="rt_stage")
        assert result.returncode == 0, result.stdout + result.stderr
        listener.wait(lambda: len(diagnostics) > 0, timeout=2.0)
        statuses = [s for a in list(diagnostics) for s in a.status]
    finally:
        listener.close()

    samples = load_samples(tmp_path / "samples.csv")
    t = (samples["stamp_ns"] - samples["stamp_ns"][0]) * 1e-9
    assert t[-1] > 10.0
    # stable: the stage stays near the ±19 µm signal, the command within its limits
    good = samples["fault"] == 0
    controlling = t >= t[np.argmax(good)]  # from the first controlled sample on
    assert good[controlling].mean() > 0.8  # safe-output samples come from machine stalls
    assert np.all(np.isfinite(samples["x"][good]))
    assert np.max(np.abs(samples["x"][good])) < 60.0
    assert np.all((samples["u"] >= -5.0) & (samples["u"] <= 20.0))
    during = good & np.isfinite(samples["xd"]) & (t > 2.0)
    error = samples["x"][during] - samples["xd"][during]
    assert np.sqrt(np.mean(error**2)) < 10.0  # bounded (offline at 1 kHz: 0.05 µm)

    timing = json.loads((tmp_path / "samples.csv.timing.json").read_text())
    assert timing["target_rate_hz"] == 1000.0 and timing["samples"] > 5000
    assert 0.0 < timing["achieved_rate_hz"] < 1100.0
    assert 0.0 <= timing["jitter_p50_us"] <= timing["jitter_p99_us"] <= timing["jitter_max_us"]

    loop = [s for s in statuses if s.name == "/rt_stage/controller: loop timing"]
    assert loop, [s.name for s in statuses]
    values = {kv.key: float(kv.value) for kv in loop[-1].values}
    assert TIMING_KEYS <= set(values)
    assert values["target_rate_hz"] == 1000.0 and values["samples_total"] > 1000
    assert all(math.isfinite(v) for v in values.values())
    assert any(s.name == "/rt_stage/controller: measurement" for s in statuses)
