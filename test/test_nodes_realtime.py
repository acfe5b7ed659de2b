"""Real time at 1 kHz (realtime_1khz preset, law ntsmc_1khz): what the loop guarantees
when the machine stalls, tested by provoking the stalls.

One run of the three nodes (wall clock) tracks a slow sine while the test stops the
plant process, then the controller process, with SIGSTOP/SIGCONT for 50 ms and for
300 ms each, every stall centred on a zero crossing of the sine (where it moves
fastest). Asserted: after every stall the tracking error is under 1 µm from 1 s after
the stall's end on; the voltage never leaves [u_min, u_max]; the controller reports
the stalls in /diagnostics (measurement ERROR while the plant is stopped; stall and
gap counts and the longest gaps in `loop timing`) and in its timing file; every node
exits 0. No wall-clock speed is asserted: the rate and jitter figures are checked for
presence and consistency only (scripts/bench_ros.py prints them).

Why this reference. A stall of D ms of either node holds the voltage while the
reference moves on, so the error grows to about |xd'|·D, and the loop removes it
within ≈ 30 ms once the stall ends (QuasiStaticNtsmc re-synchronises its command
with the reference after a gap; test/test_quasi_static.py). The sine here, 8 µm at
0.2 Hz, moves at most |xd'| = 2π·0.2·8 ≈ 10 µm/s, so a random stall of the machine of
D ms costs at most ≈ 0.01·D µm on top of a tracking error of ≈ 0.05 µm: under the
1 µm bound for any stall shorter than ≈ 95 ms. Random stalls on this shared 2-core
machine with a CPU hog on one core are mostly tens of ms, so they cannot by
themselves break the bound. The provoked 300 ms stall at a zero crossing moves the
reference ≈ 3 µm, so it does (the test checks that it did), and a loop that lets its
command catch up along the slow error dynamics instead of re-synchronising it (the
loop before this test: dt capped at 2 periods) fails here (measured: 1.4 µm 1 s after
the plant's 300 ms stall, 6.1 µm after the controller's): the test tells the two
apart. Under heavier load (the hog and other jobs: load average 4 – 11) random
stalls of 100 – 400 ms were seen, up to 27 longer than 80 ms in one run. Those are
not what this test is about, but their samples are not thrown away: a random stall
of D s (longer than RANDOM_STALL_MS) may by itself add V_MAX·D to the error, so for
RECOVERY_S after it the bound is 1 µm + V_MAX·D; everywhere else it is 1 µm.

The provoked stalls are located in the samples, not from when the signals were
sent: a stall is the longest interval between two good samples (fault = 0: not in
the safe output) around the signal, on the samples' time stamps. In real time the
stamp is the wall clock at the start of the tick (samples.csv also has wall_ns, the
wall time at which the computation ended: a stall inside a tick puts a sample
computed from data before the stall after it, so wall_ns does not delimit stalls).
Its end is the first good sample after it.
"""

from __future__ import annotations

import json
import math
import re
import signal
import time

import numpy as np
import pytest

from nodes_support import (Listener, load_samples, namespaced_params, start_node,
                           stop, wait_for_line)

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

NS = "stall_stage"
AMPLITUDE_UM, FREQUENCY_HZ, DURATION_S = 8.0, 0.2, 15.0
U_MIN, U_MAX = -5.0, 20.0
TIMEOUT_PERIODS = 10  # measurement_timeout_periods at 1 kHz: 10 ms
BOUND_UM = 1.0
RECOVER_WITHIN_S = 1.0
V_MAX = 2 * math.pi * FREQUENCY_HZ * AMPLITUDE_UM  # µm/s, the sine's fastest
RANDOM_STALL_MS = 20.0  # after a longer random stall of D s the bound is 1 µm + V_MAX·D
RECOVERY_S = 0.2  # ... for this long after its end (the loop needs ≈ 30 ms)
# (node, stall length s, zero crossing of the sine at which the stall is centred, s)
STALLS = (("plant", 0.05, 5.0), ("plant", 0.3, 7.5),
          ("controller", 0.05, 10.0), ("controller", 0.3, 12.5))
TIMING_KEYS = {"target_rate_hz", "achieved_rate_hz", "achieved_rate_hz_total",
               "jitter_p50_us", "jitter_p99_us", "jitter_max_us", "overruns_total",
               "samples_total", "stalls_total", "longest_gap_ms", "measurement_gaps_total",
               "longest_measurement_gap_ms"}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """Run the experiment with the four provoked stalls; return what it produced."""
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import Header

    from pea_stage.nodes.common import DONE_QOS

    out = tmp_path_factory.mktemp("stalls")
    params = namespaced_params(out / "params.yaml", NS)
    common = ("--params-file", str(params), "-r", f"__ns:=/{NS}")
    limits = ("-p", f"u_min:={U_MIN}", "-p", f"u_max:={U_MAX}")
    listener = Listener("stall_test")
    diagnostics = listener.collect(DiagnosticArray, "/diagnostics")
    done = listener.collect(Header, f"/{NS}/experiment_done", DONE_QOS)
    nodes = {
        "plant": start_node("plant", *common, *limits, log=out / "plant.log"),
        "controller": start_node(
            "controller", *common, *limits, "-p", f"sample_log:={out / 'samples.csv'}",
            "-p", f"measurement_timeout_periods:={TIMEOUT_PERIODS}",
            log=out / "controller.log"),
        "trajectory": start_node(
            "trajectory", *common, "-p", "experiment:=sine",
            "-p", f"sine.amplitude_um:={AMPLITUDE_UM}",
            "-p", f"sine.frequency_hz:={FREQUENCY_HZ}", "-p", f"sine.duration:={DURATION_S}",
            log=out / "trajectory.log"),
    }
    sent = []  # (node, D, wall ns when SIGSTOP was sent, wall ns when SIGCONT was sent)
    codes = {}
    try:
        # The experiment's t = 0 (ROS time = wall clock here), as the trajectory says.
        # (Not from the first reference message the test receives: under load the
        # test's subscription can match seconds late and miss the first chunks.)
        trajectory_log = out / "trajectory.log"
        assert wait_for_line(trajectory_log, "starts at t =", timeout=60.0), \
            {name: (out / f"{name}.log").read_text() for name in nodes}
        start_ns = round(float(re.search(r"starts at t = ([0-9.]+) s",
                                         trajectory_log.read_text()).group(1)) * 1e9)
        first_stop = start_ns / 1e9 + STALLS[0][2] - STALLS[0][1] / 2
        assert listener.wait(lambda: len(diagnostics) > 0, first_stop - time.time()), \
            "the test's /diagnostics subscription did not match before the first stall"
        for name, length, crossing in STALLS:
            begin = start_ns / 1e9 + crossing - length / 2
            time.sleep(max(0.0, begin - time.time()))
            process = nodes[name]
            stopped = time.time_ns()
            process.send_signal(signal.SIGSTOP)
            try:
                time.sleep(length)
            finally:
                process.send_signal(signal.SIGCONT)
            sent.append((name, length, stopped, time.time_ns()))
        assert listener.wait(lambda: len(done) > 0, timeout=DURATION_S + 60.0)
        time.sleep(0.2)  # the last diagnostics on their way
    finally:
        for process in nodes.values():
            if process.poll() is None:
                process.send_signal(signal.SIGCONT)  # a stopped process ignores SIGTERM
        for name, process in nodes.items():
            codes[name] = stop(process)
        with listener.lock:
            statuses = [(a.header.stamp.sec * 10**9 + a.header.stamp.nanosec, s)
                        for a in diagnostics for s in a.status]
        listener.close()
    (out / "stalls.json").write_text(json.dumps({"start_ns": start_ns, "sent": sent}))
    return {"out": out, "samples": load_samples(out / "samples.csv"), "start_ns": start_ns,
            "sent": sent, "statuses": statuses, "codes": codes,
            "timing": json.loads((out / "samples.csv.timing.json").read_text()),
            "logs": {name: (out / f"{name}.log").read_text() for name in nodes}}


def good_intervals(samples):
    """(begin, end) stamps (ns, wall clock) of every interval between good samples."""
    stamp = samples["stamp_ns"][samples["fault"] == 0]
    return np.stack([stamp[:-1], stamp[1:]], axis=1)


def locate(samples, stopped_ns, resumed_ns):
    """The provoked stall in the samples: the longest interval between good samples
    that overlaps the time the process was stopped (on the samples' stamps)."""
    intervals = good_intervals(samples)
    near = (intervals[:, 1] > stopped_ns) & (intervals[:, 0] < resumed_ns)
    assert near.any(), "no sample around the stall"
    candidates = intervals[near]
    return tuple(candidates[np.argmax(candidates[:, 1] - candidates[:, 0])])


def test_nodes_exit_cleanly_after_the_stalls(run):
    assert run["codes"] == {"plant": 0, "controller": 0, "trajectory": 0}, run["logs"]
    assert [s[:2] for s in run["sent"]] == [s[:2] for s in STALLS]


@pytest.mark.parametrize("index", range(len(STALLS)),
                         ids=[f"{node}-{int(d * 1000)}ms" for node, d, _ in STALLS])
def test_tracking_recovers_within_1s_of_a_stall(run, index):
    samples, start_ns = run["samples"], run["start_ns"]
    name, length, stopped, resumed = run["sent"][index]
    begin, end = locate(samples, stopped, resumed)
    # The stall is in the data: the controller computed nothing (its own stall), or
    # had no fresh measurement for longer than the timeout (the plant's). (2 ms: the
    # signal lands a little after the test took its time stamp.)
    slack = (2 if name == "controller" else TIMEOUT_PERIODS + 5) * 1_000_000
    assert end - begin >= length * 1e9 - slack, (name, length, (end - begin) / 1e6)

    stamp, fault = samples["stamp_ns"], samples["fault"]  # real time: the wall clock
    error = np.abs(samples["x"] - samples["xd"])
    in_experiment = (stamp >= start_ns) & (stamp <= start_ns + DURATION_S * 1e9)
    good = (fault == 0) & in_experiment & np.isfinite(error)
    if length >= 0.3:  # the stall moved the reference by ≈ 3 µm: a real disturbance
        around = good & (stamp >= begin) & (stamp <= end + 50_000_000)
        assert np.max(error[around]) > 2.0 * BOUND_UM, np.max(error[around])

    # What a random stall of D s may add by itself, for RECOVERY_S after it: V_MAX·D.
    provoked = [(s[2], s[3]) for s in run["sent"]]
    others = [(b, e) for b, e in good_intervals(samples)  # random stalls, not provoked
              if e - b > RANDOM_STALL_MS * 1e6
              and not any(b <= r and e >= o for o, r in provoked)]
    allowed = np.full(len(stamp), BOUND_UM)
    for b, e in others:
        after_it = (stamp >= e) & (stamp <= e + RECOVERY_S * 1e9)
        allowed[after_it] = np.maximum(allowed[after_it], BOUND_UM + V_MAX * (e - b) / 1e9)
    # The window checked: from 1 s after the stall's end to the next provoked stall.
    next_stop = run["sent"][index + 1][2] if index + 1 < len(STALLS) else math.inf
    window = good & (stamp >= end + RECOVER_WITHIN_S * 1e9) & (stamp < next_stop)
    assert window.sum() > 100, window.sum()  # (no rate is asserted: any rate has more)
    excess = error - allowed
    worst = np.max(excess[window])
    late = good & (stamp >= end) & (stamp < next_stop) & (excess >= 0.0)
    recovery = (stamp[late].max() - end) / 1e9 if late.any() else 0.0
    print(f"\n{name} stopped {length * 1e3:.0f} ms: gap in the samples "
          f"{(end - begin) / 1e6:.1f} ms, last error over the bound {recovery:.3f} s after "
          f"its end; from +{RECOVER_WITHIN_S} s on: worst error {np.max(error[window]):.4f} "
          f"µm, {worst:+.4f} µm from its bound ({len(others)} random stalls > "
          f"{RANDOM_STALL_MS:g} ms in the run; bound raised for "
          f"{(window & (allowed > BOUND_UM)).sum()} of {window.sum()} samples)")
    assert worst < 0.0, (name, length, worst, recovery)


def test_the_voltage_never_leaves_its_limits(run):
    u = run["samples"]["u"]
    assert np.all(np.isfinite(u)) and len(u) > 1000  # (no rate is asserted)
    assert np.all((u >= U_MIN) & (u <= U_MAX)), (u.min(), u.max())


def test_diagnostics_show_the_stalls(run):
    from diagnostic_msgs.msg import DiagnosticStatus

    statuses, sent, samples = run["statuses"], run["sent"], run["samples"]
    measurement = [(t, s) for t, s in statuses if s.name == f"/{NS}/controller: measurement"]
    for name, length, stopped, resumed in sent:
        if name != "plant":
            continue
        # While the plant is stopped the controller's samples are faults (measurement
        # missing); the diagnostics say ERROR when that began and OK when it ended.
        # (A 50 ms stall can pass unseen if the controller was starved meanwhile.)
        begin, end = locate(samples, stopped, resumed)
        stamp = samples["stamp_ns"]
        faults = (stamp > begin) & (stamp < end) & (samples["fault"] == 1)
        assert faults.any() or length < 0.3, (length, "no fault sample in the stall")
        if not faults.any():
            continue
        onset, back = stamp[faults][0], end
        seen = [(t - onset) / 1e6 for t, s in measurement]
        assert any(s.level == DiagnosticStatus.ERROR and "missing" in s.message
                   and onset <= t <= onset + 200_000_000 for t, s in measurement), seen
        assert any(s.level == DiagnosticStatus.OK and back <= t <= back + 200_000_000
                   for t, s in measurement), seen

    loop = [s for _, s in statuses if s.name == f"/{NS}/controller: loop timing"]
    assert loop, {s.name for _, s in statuses}
    values = {kv.key: float(kv.value) for kv in loop[-1].values}
    assert TIMING_KEYS <= set(values), set(values)
    longest = {name: max(d for n, d, _, _ in sent if n == name)
               for name in ("plant", "controller")}
    # the controller's own stalls (≥ 10 ms): both provoked ones, and the longest of them
    assert values["stalls_total"] >= 2
    assert values["longest_gap_ms"] >= longest["controller"] * 1e3 - 2.0
    # measurement gaps: both plant stalls (and the controller's own, when its first
    # tick on waking runs before it has taken the measurements queued meanwhile)
    assert values["measurement_gaps_total"] >= 2
    assert values["longest_measurement_gap_ms"] >= longest["plant"] * 1e3 - 2.0
    assert loop[-1].level == DiagnosticStatus.WARN  # overruns happened: not OK
    assert "safe output" in run["logs"]["controller"]
    stalled = [float(ms) for ms in re.findall(r"plant loop stalled for (\d+) ms",
                                              run["logs"]["plant"])]
    assert stalled and max(stalled) >= longest["plant"] * 1e3, stalled


def test_rate_and_jitter_are_reported_in_the_timing_file_and_diagnostics(run):
    """The stated figures are there and consistent; no speed is asserted."""
    timing, samples = run["timing"], run["samples"]
    assert timing["timing"] == "realtime" and timing["target_rate_hz"] == 1000.0
    assert 1000 < timing["samples"] <= len(samples["u"])
    assert 0.0 < timing["achieved_rate_hz"] < 1100.0
    assert 0.0 <= timing["jitter_p50_us"] <= timing["jitter_p99_us"] <= timing["jitter_max_us"]
    # the provoked 300 ms stall of the controller is in the figures (a period of
    # ≥ 300 ms: jitter ≥ 299 ms; that long without a command: the longest gap)
    stall = max(d for n, d, _, _ in run["sent"] if n == "controller")
    assert timing["jitter_max_us"] >= (stall - 0.001 - 0.002) * 1e6
    assert timing["longest_gap_ms"] >= (stall - 0.002) * 1e3
    assert timing["overruns"] >= timing["stalls_total"] >= 2

    loop = [s for _, s in run["statuses"] if s.name == f"/{NS}/controller: loop timing"]
    values = {kv.key: float(kv.value) for kv in loop[-1].values}
    assert values["target_rate_hz"] == 1000.0 and values["samples_total"] > 1000
    assert all(math.isfinite(v) for v in values.values())
    assert 0.0 <= values["jitter_p50_us"] <= values["jitter_p99_us"] <= values["jitter_max_us"]
    assert "realtime ntsmc_1khz at 1000 Hz" in loop[-1].message
