"""The live view: the `live` node's Foxglove WebSocket server beside a running fast loop.

A WebSocket client speaking Foxglove's protocol (foxglove-sdk 0.30 names it
``foxglove.sdk.v1``, the successor of ``foxglove.websocket.v1``; the client offers
both) lists the channels, subscribes, and the position and error it receives equal
the samples the recorder took into the bag from the same run, sample for sample (k).
The parameters are served read-only. Without foxglove-sdk, `live` exits 2 naming
the extra to install.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from nodes_support import (ROOT, node_env, run_experiment, script_module, start_node, stop,
                           wait_for_line)
from pea_stage.live.client import SUBPROTOCOLS, FoxgloveClient
from pea_stage.params import defaults
from pea_stage.recording.reader import open_bag
from pea_stage.recording.samples import fast_samples

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

pytest.importorskip("foxglove")
pytest.importorskip("websockets")

DURATION = 2.0
WANTED = ("/measured_state", "/controller_state", "/live/error", "/live/timing",
          "/live/safety", "/diagnostics")


def start_live(log, *options):
    return subprocess.Popen([sys.executable, "-m", "pea_stage.nodes.live", *options],
                            cwd=ROOT, env=node_env(), stdout=open(log, "w"),  # noqa: SIM115
                            stderr=subprocess.STDOUT, text=True)


def test_the_live_view_serves_the_samples_the_recorder_took(tmp_path):
    params = script_module("bench_fastloop").stage_parameters(DURATION, 10_000.0, 0)
    params["start_subscribers"] = 2  # the recorder and the live node
    (tmp_path / "params.yaml").write_text(yaml.safe_dump({"stage": {"ros__parameters": params}}))
    recorder = start_node("recorder", "-p", f"output:={tmp_path / 'bag'}", "-p",
                          "topics:=[samples,/diagnostics,experiment_done]",
                          log=tmp_path / "recorder.log")
    live = start_live(tmp_path / "live.log", "--port", "0")
    node = client = None
    try:
        assert wait_for_line(tmp_path / "live.log", "serving on ws://127.0.0.1:", 60), \
            (tmp_path / "live.log").read_text()
        port = re.search(r"serving on ws://127\.0\.0\.1:(\d+)",
                         (tmp_path / "live.log").read_text()).group(1)
        client = FoxgloveClient(f"ws://127.0.0.1:{port}")
        assert client.wait(lambda: set(WANTED) <= set(client.channels)), client.channels
        assert client.ws.subprotocol in SUBPROTOCOLS
        client.subscribe(WANTED)
        assert wait_for_line(tmp_path / "recorder.log", "recording to", 60)
        node = start_node("stage", "--params-file", str(tmp_path / "params.yaml"),
                          log=tmp_path / "stage.log")
        assert node.wait(180) == 0, (tmp_path / "stage.log").read_text()
        assert recorder.wait(60) == 0, (tmp_path / "recorder.log").read_text()
        last = int(round(DURATION * 1e4))
        assert client.wait(lambda: any(m["k"] == last for _, m in
                                       client.messages.get("/live/error", [])), 30)
        # the parameters, read-only: a set request is answered with the value unchanged
        client.send({"op": "getParameters", "parameterNames": ["rate_hz", "u_max"], "id": "g"})
        client.send({"op": "setParameters", "id": "s",
                     "parameters": [{"name": "u_max", "value": 1.0}]})
        assert client.wait(lambda: len(client.replies("parameterValues")) >= 2)
    finally:
        if client is not None:
            client.close()
        for process in (node, recorder, live):
            if process is not None:
                stop(process)
    check_against_the_bag(client.messages, open_bag(tmp_path / "bag"))
    values = {r["id"]: {p["name"]: p["value"] for p in r["parameters"]}
              for r in client.replies("parameterValues") if r.get("id")}
    u_max = (defaults("stage") | params)["u_max"]
    assert values["g"] == {"rate_hz": 10_000.0, "u_max": u_max}
    assert values["s"] == {"u_max": u_max}  # unchanged


def check_against_the_bag(messages: dict, bag) -> None:
    records = fast_samples(bag)
    k = records["k"].astype(int)
    errors = messages["/live/error"]
    got_k = np.array([m["k"] for _, m in errors])
    # ≈ 1 kHz: every 10th sample of the 10 kHz loop, each once, in order, none lost
    assert np.all(got_k % 10 == 0) and np.all(np.diff(got_k) == 10), got_k[:20]
    assert got_k[0] == 0 and got_k[-1] == k[-1]
    index = np.searchsorted(k, got_k)
    np.testing.assert_array_equal(k[index], got_k)
    y, xd = records["y_m"][index], records["xd_m"][index]
    np.testing.assert_array_equal([m["position_m"] for _, m in errors], y)
    np.testing.assert_array_equal([m["error_m"] for _, m in errors], y - xd)
    np.testing.assert_array_equal([m["voltage_v"] for _, m in errors], records["u_v"][index])
    assert np.ptp(y) > 1e-6  # the stage moved: the equalities compare real data
    # the JointState mirror: the same position, stamped like the error message
    states = messages["/measured_state"]
    assert len(states) == len(errors)
    np.testing.assert_array_equal([m["position"][0] for _, m in states], y)
    stamps = [(m["timestamp"]["sec"], m["timestamp"]["nsec"]) for _, m in errors]
    assert stamps == [(m["header"]["stamp"]["sec"], m["header"]["stamp"]["nsec"])
                      for _, m in states]
    ns = np.array([s * 1_000_000_000 + n for s, n in stamps])
    assert np.all(np.abs(np.diff(ns) - 1_000_000) <= 2)  # 1 kHz, on the samples' clock
    references = [m["position"][0] for _, m in messages["/controller_state"]]
    np.testing.assert_array_equal(references, xd)
    # the loop's timing and safety state, from /diagnostics
    timing = messages["/live/timing"]
    assert timing and all(m["target_rate_hz"] == 10_000.0 for _, m in timing)
    assert any("lateness_us_p99" in m for _, m in timing)
    safety = messages["/live/safety"]
    assert safety and all(m["level"] == 0 and m["state"] == "ok" for _, m in safety)
    assert any(m.get("u_max_v") is not None for _, m in safety)
    assert messages["/diagnostics"][0][1]["status"][0]["name"].endswith("fast loop")


def test_live_without_foxglove_says_how_to_install_it_and_exits_2():
    code = ("import sys; sys.modules['foxglove'] = None\n"
            "from pea_stage.nodes.live import main\nmain(['live'])")
    result = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=node_env(),
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stderr
    assert "pip install .[live]" in result.stderr and "foxglove-sdk" in result.stderr


def test_live_binds_to_this_machine_unless_told(monkeypatch):
    from pea_stage.nodes.live import parse_options

    assert parse_options([]).host == "127.0.0.1" and parse_options([]).port == 8765
    assert parse_options(["--host", "0.0.0.0"]).host == "0.0.0.0"
    with pytest.raises(SystemExit):
        parse_options(["--port", "70000"])


def test_the_layout_reads_topics_the_live_server_and_a_bag_both_have():
    from pea_stage.live.schemas import CHANNELS
    from pea_stage.params import defaults

    layout = json.loads((ROOT / "docs" / "foxglove" / "pea_stage_layout.json").read_text())
    text = json.dumps(layout)
    topics = {re.match(r"(/[\w/]+?)(\.|$)", path).group(1) for path in
              re.findall(r'"(?:value|path|topicToRender)": "(/[^"]+)"', text)}
    panels = set(re.findall(r'"panelType": "(\w+)"', text))
    assert {"Plot", "Gauge", "Indicator", "DiagnosticsSummary", "Parameters"} <= panels
    assert topics <= set(CHANNELS), topics - set(CHANNELS)
    recorded = {"/" + t.lstrip("/") for t in defaults("recorder")["topics"]}
    shared = topics - {t for t in topics if t.startswith("/live/")}
    assert shared == {"/measured_state", "/controller_state", "/diagnostics"} <= recorded
    # every plotted path names a field of its channel's schema
    for path in re.findall(r'"value": "(/[^"]+)"', text):
        topic, field = re.match(r"(/[\w/]+?)\.(\w+)", path).groups()
        assert field in CHANNELS[topic][0]["properties"], path


def test_the_live_view_of_a_lockstep_run_pairs_state_and_law_by_stamp(tmp_path):
    from pea_stage.recording.runs import load_run, measured_states

    live = start_live(tmp_path / "live.log", "--port", "0")
    client = None
    try:
        assert wait_for_line(tmp_path / "live.log", "serving on ws://", 60)
        port = re.search(r"serving on ws://127\.0\.0\.1:(\d+)",
                         (tmp_path / "live.log").read_text()).group(1)
        client = FoxgloveClient(f"ws://127.0.0.1:{port}")
        assert client.wait(lambda: "/live/error" in client.channels)
        client.subscribe(["/live/error", "/controller_state"])
        # the first sample waits for the controller, the recorder and the live node on
        # measured_state
        result = run_experiment(tmp_path / "run", "thesis", "trajectory:step.duration:=0.5",
                                "plant:start_subscribers:=3", bag=tmp_path / "bag")
        assert result.returncode == 0, result.stdout + result.stderr
        assert client.wait(lambda: len(client.messages.get("/live/error", [])) >= 400, 30)
        time.sleep(1.0)  # the last batches
    finally:
        if client is not None:
            client.close()
        stop(live)
    errors = client.messages["/live/error"]
    stamps = np.array([m["timestamp"]["sec"] * 10**9 + m["timestamp"]["nsec"] for _, m in errors])
    # every 10th sample (1 kHz), on the 1 ms grid; a lockstep loop does not wait for the
    # live node, which may lose a message on a loaded machine: a gap, never a shift
    steps = np.diff(stamps)
    assert np.all(steps % 1_000_000 == 0) and np.all(steps > 0), np.unique(steps)
    assert len(stamps) >= 0.9 * (1 + (stamps[-1] - stamps[0]) // 1_000_000), \
        (len(stamps), (tmp_path / "live.log").read_text()[-600:])  # where they were lost
    states = measured_states(tmp_path / "bag")
    run = load_run(tmp_path / "bag")
    # compare where both have the sample (the live node may lose one, see above)
    both = np.isin(stamps, states.stamp_ns)
    assert both.mean() > 0.9 and both[-1], both.mean()
    errors, stamps = [m for (_, m), b in zip(errors, both) if b], stamps[both]
    index = np.searchsorted(states.stamp_ns, stamps)
    y = states.x[index] * 1e-6
    np.testing.assert_allclose([m["position_m"] for m in errors], y, rtol=0, atol=1e-18)
    # the reference: the bag's controller_state at those stamps (run.t: from the first
    # sample, stamped like the first measurement in lockstep)
    first = int(states.stamp_ns[0])
    xd = np.interp(stamps, first + np.round(run.t * 1e9), run.xd) * 1e-6
    np.testing.assert_allclose([m["reference_m"] for m in errors], xd, rtol=0, atol=1e-15)
    assert np.ptp(y) > 1e-6 and len(errors) >= 400  # the step's rise, 0.5 s at 1 kHz


def test_a_lost_lockstep_message_leaves_a_gap_not_a_shift():
    from pea_stage.live.lockstep import LockstepPairer

    pairer = LockstepPairer()
    period = 100_000  # 10 kHz
    for k in range(30):
        ns = 1_000_000_000 + k * period
        pairer.state(ns, float(k), 0.5)
        if k != 7:  # the law's message of sample 7 is lost
            assert pairer.law(ns, 2.0 * k, 0.0, 0.0)
    columns = pairer.drain()
    assert pairer.period_ns == period
    assert list(columns["k"]) == [k for k in range(30) if k != 7]
    np.testing.assert_array_equal(columns["y_m"], columns["k"])
    assert pairer.drain() is None


def test_a_law_sample_that_arrives_before_its_state_is_paired_all_the_same():
    from pea_stage.live.lockstep import LockstepPairer

    pairer = LockstepPairer()
    period = 100_000  # 10 kHz
    stamps = [1_000_000_000 + k * period for k in range(40)]
    laws = [ns for k, ns in enumerate(stamps) if k != 12]  # the law of sample 12 lost
    states = [ns for k, ns in enumerate(stamps) if k != 25]  # the state of 25 lost
    # the state queue 5 samples behind the law queue, as a lagging executor takes them
    events = [("law", ns) for ns in laws[:5]]
    for i, ns in enumerate(states):
        events.append(("state", ns))
        if i + 5 < len(laws):
            events.append(("law", laws[i + 5]))
    paired = 0
    for kind, ns in events:
        k = (ns - stamps[0]) // period
        if kind == "state":
            paired += pairer.state(ns, float(k), 0.5)
        else:
            paired += pairer.law(ns, 2.0 * k, 0.0, 0.0)
    columns = pairer.drain()
    expected = [k for k in range(40) if k not in (12, 25)]
    assert paired == pairer.paired == len(expected)
    assert pairer.unpaired == 2  # the partners of the two lost messages
    assert list(columns["k"]) == expected
    np.testing.assert_array_equal(columns["y_m"], columns["k"])
    np.testing.assert_array_equal(columns["xd_m"], 2.0 * columns["k"])

