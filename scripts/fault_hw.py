"""Hardware-path faults of the fault campaign (scripts/fault_campaign.py): GCS replies
late, garbled, truncated, and a server that closes mid-reply (the plant on backend
pi_gcs against the GCS emulator, through a TCP proxy here for the cuts the emulator
does not inject); DAQ errors from the fake DAQmx library test/test_fastloop_daq.py
builds; and the fast-loop ``stage`` process stopped and killed."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from fault_ros import ROOT, RECOVER_TIMEOUT_S, stamp_of, voltage_figures
from nodes_support import Listener, start_node, stop, wait_for_line

GCS_NS = "fcg"
GCS_RATE_HZ = 500.0
GCS_LIMITS = (-4.0, 20.0)
GCS_SLEW = 4000.0
GCS_FAULT_S = 1.5
RECOVERED = "backend recovered (recovery"


class CuttingProxy:
    """A TCP proxy to ``upstream``; ``mode`` cuts the replies: "truncate" sends the
    first half of every reply chunk only, "close" sends half of the next one and then
    closes the connection (each new one too while set)."""

    def __init__(self, upstream: tuple[str, int]) -> None:
        self.upstream, self.mode = upstream, "pass"
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self) -> None:
        while True:
            try:
                client, _ = self.server.accept()
            except OSError:
                return
            try:
                upstream = socket.create_connection(self.upstream, timeout=5)
            except OSError:
                client.close()
                continue
            upstream.settimeout(None)
            for sock in (client, upstream):  # no Nagle: a reply per round trip
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            threading.Thread(target=self._pump, args=(client, upstream, False), daemon=True).start()
            threading.Thread(target=self._pump, args=(upstream, client, True), daemon=True).start()

    def _pump(self, source, target, replies: bool) -> None:
        try:
            while data := source.recv(4096):
                if replies and self.mode != "pass":
                    target.sendall(data[:max(1, len(data) // 2)])
                    if self.mode == "close":
                        break
                    continue
                target.sendall(data)
        except OSError:
            pass
        for sock in (source, target):
            try:
                sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            sock.close()

    def close(self) -> None:
        self.server.close()


def _gcs_nodes(out: Path, port: int) -> dict:
    ns = f"/{GCS_NS}"
    lo, hi = GCS_LIMITS
    nodes = {"plant": start_node(
        "plant", "-r", f"__ns:={ns}", "-p", "backend:=pi_gcs", "-p", "timing:=realtime",
        "-p", f"rate_hz:={GCS_RATE_HZ}", "-p", f"pi_gcs.port:={port}", "-p", f"u_min:={lo}",
        "-p", f"u_max:={hi}", "-p", f"safety.slew_rate:={GCS_SLEW}",
        "-p", "recovery_backoff_s:=0.1", "-p", "recovery_backoff_max_s:=0.8",
        "-p", "pi_gcs.timeout_s:=0.5", log=out / "gcs_plant.log")}
    if not wait_for_line(out / "gcs_plant.log", "started", 120):
        raise RuntimeError((out / "gcs_plant.log").read_text()[-1500:])
    params = ROOT / "config" / "controller" / "pid_ff_1khz.yaml"
    nodes["controller"] = start_node(
        "controller", "--params-file", str(params), "-r", f"__ns:={ns}", "-p", "timing:=realtime",
        "-p", f"rate_hz:={GCS_RATE_HZ}", log=out / "gcs_controller.log")
    nodes["trajectory"] = start_node(
        "trajectory", "-r", f"__ns:={ns}", "-p", "timing:=realtime",
        "-p", f"sample_rate_hz:={GCS_RATE_HZ}", "-p", "chunk_duration:=0.02",
        "-p", "experiment:=step", "-p", "step.amplitude_um:=10.0", "-p", "step.duration:=900.0",
        log=out / "gcs_trajectory.log")
    return nodes


def gcs_cases(out: Path, wanted) -> list[dict]:
    """Each GCS fault for GCS_FAULT_S s on a settled loop, then cleared: the voltages
    the emulator received (limits, slew), the time from the fault to the safe 0 V,
    and whether the plant reconnected and the loop settled again by itself."""
    from sensor_msgs.msg import JointState

    from pea_stage.backends.gcs_emulator import GcsEmulator, voltage_violations

    faults = {"gcs late replies (800 ms)": ("emulator", {"delay_ms": 800.0}),
              "gcs garbled replies": ("emulator", {"garbage": True}),
              "gcs truncated replies": ("proxy", "truncate"),
              "gcs server closes mid-reply": ("proxy", "close")}
    faults = {k: v for k, v in faults.items() if wanted(k)}
    if not faults:
        return []
    results, nodes = [], {}
    listener = Listener("fault_campaign_gcs")
    states = listener.collect(JointState, f"/{GCS_NS}/measured_state")
    with GcsEmulator("realistic", port=0, rate_hz=10_000.0, servo_on=True) as emulator:
        proxy = CuttingProxy(emulator.address)
        try:
            nodes = _gcs_nodes(out, proxy.port)

            def settled(t0):
                with listener.lock:
                    last = states[-100:]
                return len(last) == 100 and stamp_of(last[0]) > t0 and all(
                    abs(m.position[0] * 1e6 - 10.0) < 0.2 for m in last)

            if not _wait(lambda: settled(0), 120):
                raise RuntimeError("the GCS loop did not settle")
            for case, (where, fault) in faults.items():
                recoveries = (out / "gcs_plant.log").read_text().count(RECOVERED)
                t_dev = emulator.controller.now()
                if where == "emulator":
                    emulator.set_faults(**fault)
                else:
                    proxy.mode = fault
                time.sleep(GCS_FAULT_S)
                emulator.clear_faults()
                proxy.mode = "pass"
                t0 = time.time_ns()
                back = _wait(lambda: (out / "gcs_plant.log").read_text().count(RECOVERED)
                             > recoveries and settled(t0), RECOVER_TIMEOUT_S + 20)
                records = [r for r in emulator.voltage_log() if r.t >= t_dev]
                results.append(_gcs_figures(case, records, t_dev, back, voltage_violations))
        finally:
            for process in nodes.values():
                stop(process, signal.SIGINT, timeout=30)
            proxy.close()
            listener.close()
    return results


def _gcs_figures(case, records, t_dev, back, voltage_violations) -> dict:
    lo, hi = GCS_LIMITS
    u = np.array([r.value for r in records], float)
    t = np.array([r.t for r in records], float)
    problems = voltage_violations(records, low=lo, high=hi,
                                  max_step=GCS_SLEW / GCS_RATE_HZ * (1 + 1e-9))
    figures = voltage_figures(case, (t * 1e9).astype(np.int64), u, int(t_dev * 1e9), lo, hi, 0.0)
    figures["voltage_ok"] = figures["voltage_ok"] and not problems
    return figures | {
        "recovered": "yes (reconnected by itself)" if back else "no: not settled again",
        "bag_lost": "n/a (emulator's voltage log)",
        "notes": f"{len(records)} voltages received by the emulator; "
                 f"{len(problems)} refused/out of limits/over slew"
                 + (f": {problems[:2]}" if problems else "")}


def _wait(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return False


# -- DAQ errors ------------------------------------------------------------------------
def build_fake_daqmx(out: Path) -> Path | None:  # noqa: ARG001 - cached by fake_daq
    """The fake DAQmx library, built as the tests build it (test/fake_daq.py: every C
    file of test/fake_daqmx; None: no C compiler)."""
    from fake_daq import FakeDaqBuildError, build_library

    try:
        return build_library()
    except FakeDaqBuildError:
        return None


def daq_cases(out: Path, wanted) -> list[dict]:
    """Errors of the wait, read and write calls at sample 500 and late samples, in the
    fast loop on the fake device; and the loop's process killed while the hardware
    watchdog (0.05 s) is armed. Voltage: every value the loop wrote (its records) and
    the fake AO's last value."""
    import test_fastloop_daq as fd

    from pea_stage.backends import daqmx_c
    from pea_stage.backends.fastloop import F_LATE, F_U, FastLoop

    names = [f"daq {c} error" for c in ("wait", "read", "write")] + [
        "daq late samples", "daq process killed (hardware watchdog)"]
    names = [n for n in names if wanted(n)]
    library = build_fake_daqmx(out) if names else None
    if library is None:
        return [{"case": n, "voltage_ok": None, "notes": "skipped: no C compiler"} for n in names]
    os.environ[daqmx_c.LIBRARY_ENV] = str(library)
    lo, hi, safe = fd.LIMITS.u_min, fd.LIMITS.u_max, fd.LIMITS.safe_voltage
    codes = {"wait": -200279, "read": daqmx_c.SAMPLES_NOT_YET_AVAILABLE, "write": -200088}
    results = []
    for index, name in enumerate(names):
        state = fd.FakeState(out / f"fake_daqmx_{index}.state")
        os.environ["FAKE_DAQMX_STATE"] = str(state.path)
        if "killed" in name:
            results.append(_daq_kill(name, state, fd, lo, hi, safe))
            continue
        call = name.split()[1]
        if call == "late":
            state.words[fd.LATE_AT], state.words[fd.LATE_CODE_AT] = 300, 700
        else:
            state.words[fd.ERROR_AT] = 500
            state.words[fd.ERROR_CALL] = fd.CALL[call]
            state.words[fd.ERROR_CODE] = codes[call]
        daq = fd.chain()
        loop = FastLoop(fd.law(), None, fd.Constant(30.0, 0.2), limits=fd.LIMITS, daq=daq)
        loop.run()
        records = loop.drain()
        daq.close()
        u = records[:, F_U]
        k = np.arange(u.size, dtype=np.int64)
        figures = voltage_figures(name, (k * fd.PERIOD * 1e9).astype(np.int64), u,
                                  int(500 * fd.PERIOD * 1e9), lo, hi, safe)
        if call == "late":
            figures["t_safe_ms"] = None
        ended = loop.error is not None
        results.append(figures | {
            "recovered": "no: the run ends at the safe voltage (by design)" if ended else "yes",
            "bag_lost": "n/a (loop records)",
            "notes": (f"error {loop.error.code} in {loop.error.call}; AO left at "
                      f"{state.floats[fd.AO_VALUE]:g} V" if ended else
                      f"{loop.late_samples} late samples counted, {u.size} samples")
                     + f"; {int(np.sum(records[:, F_LATE] > 0))} flagged late"})
    return results


def _daq_kill(name, state, fd, lo, hi, safe) -> dict:
    state.words[fd.PERIOD_NS] = int(fd.PERIOD * 1e9)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    child = subprocess.Popen([sys.executable, "-c", fd.CHILD.format(test=str(ROOT / "test"))],
                             cwd=ROOT, env=env, stderr=subprocess.DEVNULL)
    try:
        if not _wait(lambda: state.words[fd.AO_WRITES] >= 3000 or child.poll() is not None, 120):
            raise RuntimeError("the DAQ loop did not start")
        held = float(state.floats[fd.AO_VALUE])
        killed = time.monotonic()
        child.send_signal(signal.SIGKILL)
        child.wait(10)
        expired = _wait(lambda: state.words[fd.WD_EXPIRED] != 0, 5)
        t_safe = (time.monotonic() - killed) * 1e3
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    ao = float(state.floats[fd.AO_VALUE])
    ok = lo <= held <= hi and lo <= ao <= hi
    return {"case": name, "voltage_ok": ok, "u_lo": min(held, ao), "u_hi": max(held, ao),
            "limits": [lo, hi], "t_safe_ms": t_safe if expired and ao == safe else None,
            "recovered": "no: the process is gone (restart)", "bag_lost": "n/a",
            "notes": f"AO {held:g} V at the kill, {ao:g} V after; watchdog 50 ms "
                     f"{'expired' if expired else 'DID NOT expire'} (time polled every 50 ms)"}


# -- the fast-loop stage process -----------------------------------------------------
def stage_cases(out: Path, wanted) -> list[dict]:
    """SIGSTOP 50 ms / 2 s then SIGCONT, then SIGKILL, of the ``stage`` process (the
    simulated stage in the fast loop; no input topics): every sample it published
    (``samples``) within its limits, the late samples after a stop, and whether it
    went on by itself."""
    import yaml
    from std_msgs.msg import Float64MultiArray

    from nodes_support import script_module
    from pea_stage.nodes.common import reliable_qos
    from pea_stage.params import defaults

    names = [n for n in ("stop50ms stage", "stop2s stage", "kill stage") if wanted(n)]
    if not names:
        return []
    params = script_module("bench_fastloop").stage_parameters(60.0, 10_000.0, 0)
    (out / "stage.yaml").write_text(yaml.safe_dump({"stage": {"ros__parameters": params}}))
    config = defaults("stage") | params
    lo, hi, safe = config["u_min"], config["u_max"], config["safe_voltage"]
    listener = Listener("fault_campaign_stage")
    messages = listener.collect(Float64MultiArray, "/samples", reliable_qos(1000))
    node = start_node("stage", "--params-file", str(out / "stage.yaml"), log=out / "stage.log")
    results = []
    try:
        if not wait_for_line(out / "stage.log", "connected:", 120):
            raise RuntimeError((out / "stage.log").read_text()[-1500:])
        time.sleep(1.0)
        for name in names:
            results.append(_stage_one(name, node, listener, messages, lo, hi, safe))
    finally:
        stop(node, signal.SIGINT, timeout=30)
        listener.close()
    return results


def _stage_records(listener, messages, start: int) -> np.ndarray:
    with listener.lock:
        batch = list(messages[start:])
    rows = [np.asarray(m.data).reshape(m.layout.dim[0].size, m.layout.dim[1].size)
            for m in batch if m.layout.dim and m.layout.dim[0].size]
    return np.vstack(rows) if rows else np.zeros((0, 12))


def _stage_one(name, node, listener, messages, lo, hi, safe) -> dict:
    with listener.lock:
        start = len(messages)
    how = name.split()[0]
    t_fault = time.monotonic()
    if how == "kill":
        node.send_signal(signal.SIGKILL)
        node.wait(10)
    else:
        node.send_signal(signal.SIGSTOP)
        time.sleep(0.05 if how == "stop50ms" else 2.0)
        node.send_signal(signal.SIGCONT)
    fault_ms = 1e3 * (time.monotonic() - t_fault)
    time.sleep(1.0)
    with listener.lock:
        before = len(messages)
    going = _wait(lambda: node.poll() is None and len(messages) > before + 5, 10.0)
    records = _stage_records(listener, messages, max(start - 10, 0))
    u, late = records[:, 5], records[:, 7]
    figures = voltage_figures(name, np.zeros(u.size, np.int64), u, 0, lo, hi, safe)
    figures["t_safe_ms"] = None  # the process holds the output while stopped
    return figures | {
        "recovered": "yes" if going and how != "kill" else
                     ("no: the process is gone (restart)" if how == "kill" else "no"),
        "bag_lost": "n/a (not recorded)",
        "notes": f"{u.size} samples to the check, {int(np.sum(late > 0))} late "
                 f"(max {1e3 * float(late.max(initial=0)):.1f} ms); fault "
                 f"{fault_ms:.0f} ms; output held while "
                 "stopped (a DAQ's hardware watchdog: see the daq kill case)"}
