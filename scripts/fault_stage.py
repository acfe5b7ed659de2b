"""The ``stage`` node in the fault campaign (scripts/fault_campaign.py, group
``stagenode``): the fast loop in one process on backend nidaqmx against the fake
DAQmx library (test/fake_daq.py: a fake, no NI driver or hardware; its stage inside,
its sample clock paced at 10 kHz, the hardware watchdog armed, 20 ms), the trajectory
node streaming a sine (10 ± 5 µm, 1 Hz: 0.9–2.7 V, never the 0 V safe voltage), a
recorder of ``samples`` and a listener that keeps every record with its arrival time.

Each case is checked, not only measured, on three counts, and fails (FAILED in the
notes, and the campaign's exit code) if one does not hold:

* the voltage: every voltage the loop wrote in the case's window (its records) and the
  device's AO (the fake's last 4096 writes and its value now) within the effective
  limits, [u_min, u_max] ∩ the AO range ∩ piezo_limits / amplifier_gain;
* the safe state the case expects (each case says which), from the records, the node's
  process, its log and the device;
* the bag: every sample from 1 s before the case to the last one the listener had
  before the fault (a case the loop survives: at the case's end), k contiguous, in the
  run's bag, read after the recorder closed: no sample lost by the node or by the
  recorder.

A run (one fake device, stage node, recorder) holds the cases the node survives; a case
that ends the node ends its run, and the next case starts a new one.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from fault_ros import ROOT
from nodes_support import Listener, node_env, script_module, start_node, stop, wait_for_line

NS = "fs"
RATE = 10_000.0
PERIOD = 1.0 / RATE
WATCHDOG_S = 0.02
PREVIEW_S = 0.5  # the trajectory node's points ahead of its clock
STALL_S = 2.0
FLOOD_S = 2.0
FLOOD_RATE = 1000.0  # parameter sets a second
HOG_S = 6.0
TMPFS_SIZE = "2m"
SECOND_WAIT_S = 60.0  # the second node's start (imports: 20 s and more at load 12)
# the fake's watchdog is an ordinary process polling every timeout/4: at load 8-12 on
# this 2-core machine it put the AO at the safe voltage 19-88 ms after the stop or kill
WATCHDOG_SLACK_MS = 100.0
K, U, FAULT, REF = 0, 5, 10, 12  # samples columns (pea_stage/nodes/stage.py SAMPLE_FIELDS)
LATE = 7
REF_TRACK, REF_HOLD, REF_DRY = 0, 1, 2
FAULT_DAQ = 4
START_TIMEOUT_S = 120.0
BAG_BEFORE_S = 1.0  # the bag's check starts this long before the case


def stage_params(quick: bool = False) -> dict:
    """The node's parameters: the shipped 10 kHz law, the DAQ chain of
    test/test_nodes_stage_daq.py (AO ±10 V, u_max 10 V), the watchdog armed; the loop
    starts once the recorder and the listener subscribe to samples."""
    params = script_module("bench_fastloop").stage_parameters(1.0, RATE, 0)
    for name in ("stage", "initial_position_um", "initial_velocity_um_s", "spin_us",
                 "rt.sched_fifo_priority", "rt.lock_memory"):
        params.pop(name)  # rt.*: the node's defaults (SCHED_FIFO 50, locked memory)
    return params | {
        "backend": "nidaqmx", "reference_source": "topic", "exit_after_experiment": False,
        "start_subscribers": 2, "u_max": 10.0, "nidaqmx.ai_channel": "Dev1/ai0",
        "nidaqmx.ao_channel": "Dev1/ao0", "nidaqmx.piezo_limits_v": [-40.0, 200.0],
        "nidaqmx.sensor_um_per_v": 10.0, "nidaqmx.watchdog_s": WATCHDOG_S}


def limits(params: dict) -> tuple[float, float, float]:
    from pea_stage.params import defaults

    c = defaults("stage") | params
    gain = c["nidaqmx.amplifier_gain"]
    lo = max(c["u_min"], c["nidaqmx.ao_range_v"][0], c["nidaqmx.piezo_limits_v"][0] / gain)
    hi = min(c["u_max"], c["nidaqmx.ao_range_v"][1], c["nidaqmx.piezo_limits_v"][1] / gain)
    return lo, hi, c["safe_voltage"]


class StageRun:
    """One fake device, the stage node on it, a recorder of samples, the trajectory
    node, the listener; ``out``/``name``.*."""

    def __init__(self, out: Path, name: str) -> None:
        import yaml
        from std_msgs.msg import Float64MultiArray

        from fake_daq import FakeDaq, FakeStage, build_library
        from pea_stage.nodes.common import reliable_qos

        self.out, self.name = out, name
        self.params = stage_params()
        self.lo, self.hi, self.safe = limits(self.params)
        self.fake = FakeDaq(out / f"{name}.daq.state", build_library())
        self.fake.set_stage(FakeStage.from_preset("realistic", second_mode=False,
                                                  delay_samples=1, noise_rms_nm=2.0, bits=16))
        self.fake.period_s, self.fake.lockstep = PERIOD, True
        self.params_file = out / f"{name}.stage.yaml"
        self.params_file.write_text(yaml.safe_dump(
            {f"/{NS}/stage": {"ros__parameters": self.params}}))
        self.bag = out / f"{name}.bag"
        self.processes: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, Path] = {}
        self.listener = Listener(f"fault_campaign_{name}")
        self.lock, self.blocks, self.arrived = self.listener.lock, [], []
        self.listener.node.create_subscription(Float64MultiArray, f"/{NS}/samples",
                                               self._keep, reliable_qos(1000))
        self.results: list[dict] = []

    def _keep(self, msg) -> None:
        dims = msg.layout.dim
        if len(dims) == 2 and dims[0].size:
            block = np.asarray(msg.data).reshape(dims[0].size, dims[1].size)
            with self.lock:
                self.blocks.append(block)
                self.arrived.append(time.time_ns())

    # -- processes --------------------------------------------------------------------
    def stage_command(self) -> list[str]:
        return [sys.executable, "-m", "pea_stage.nodes.stage", "--ros-args", "--params-file",
                str(self.params_file), "-r", f"__ns:=/{NS}"]

    def start_stage(self, key: str = "stage", *extra: str) -> subprocess.Popen:
        self.logs[key] = self.out / f"{self.name}.{key}.log"
        process = subprocess.Popen([*self.stage_command(), *extra], cwd=ROOT,
                                   env=node_env() | self.fake.env(),
                                   stdout=open(self.logs[key], "w"),  # noqa: SIM115
                                   stderr=subprocess.STDOUT)
        self.processes[key] = process
        return process

    def start_node(self, key: str, node: str, *args: str) -> subprocess.Popen:
        count = getattr(self, "trajectories", 1) if key == "trajectory" else 1
        self.logs[key] = self.out / f"{self.name}.{key}{count if count > 1 else ''}.log"
        self.processes[key] = start_node(node, "-r", f"__ns:=/{NS}", *args, log=self.logs[key])
        return self.processes[key]

    def start_trajectory(self) -> None:
        self.trajectories = getattr(self, "trajectories", 0) + 1
        old = self.processes.get("trajectory")
        if old is not None and old.poll() is None:
            stop(old, signal.SIGINT, 30)
        self.start_node("trajectory", "trajectory", "-p", "timing:=realtime", "-p", "start_delay:=0.3",
                        "-p", f"preview:={PREVIEW_S}", "-p", "experiment:=sine",
                        "-p", "sine.amplitude_um:=5.0", "-p", "sine.offset_um:=10.0",
                        "-p", "sine.frequency_hz:=1.0", "-p", "sine.duration:=3600.0")

    def start(self) -> None:
        self.start_node("recorder", "recorder", "-p", f"output:={self.bag}",
                        "-p", "topics:=[samples,/diagnostics]", "-p", "stop_on_done:=false")
        if not wait_for_line(self.logs["recorder"], "recording to", START_TIMEOUT_S):
            raise RuntimeError("the recorder did not start: " + self.tail("recorder"))
        self.start_stage()
        if not wait_for_line(self.logs["stage"], "connected:", START_TIMEOUT_S):
            raise RuntimeError("the stage node did not start: " + self.tail("stage"))
        self.start_trajectory()
        if not self.wait_tracking(START_TIMEOUT_S):
            raise RuntimeError("the stage node is not tracking: " + self.tail("stage")
                               + self.tail("trajectory"))

    def tail(self, key: str, chars: int = 600) -> str:
        path = self.logs.get(key)
        return path.read_text(errors="replace")[-chars:] if path and path.exists() else ""

    def alive(self, key: str = "stage") -> bool:
        return self.processes[key].poll() is None

    # -- records ---------------------------------------------------------------------
    def count(self) -> int:
        with self.lock:
            return len(self.blocks)

    def records(self, start: int = 0, end: int | None = None) -> np.ndarray:
        with self.lock:
            picked = self.blocks[start:end]
        return np.vstack(picked) if picked else np.zeros((0, 13))

    def last_k(self) -> int:
        with self.lock:
            return int(self.blocks[-1][-1, K]) if self.blocks else -1

    def recent(self, n: int = 2000) -> np.ndarray:
        with self.lock:
            picked, total = [], 0
            for block in reversed(self.blocks):
                picked.append(block)
                total += block.shape[0]
                if total >= n:
                    break
        return np.vstack(picked[::-1])[-n:] if picked else np.zeros((0, 13))

    def in_state(self, ref: int, n: int = 2000) -> bool:
        """The last ``n`` records all with ``ref`` and no fault, and new ones coming."""
        before = self.count()
        time.sleep(0.05)
        last = self.recent(n)
        return (self.count() > before and last.shape[0] == n
                and bool(np.all(last[:, REF] == ref)) and not np.any(last[:, FAULT]))

    def wait_state(self, ref: int, timeout: float, n: int = 2000) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.in_state(ref, n):
                return True
            time.sleep(0.1)
        return False

    def wait_tracking(self, timeout: float = 20.0) -> bool:
        return self.wait_state(REF_TRACK, timeout)

    def ensure_tracking(self) -> str:
        """Tracking again after a case, else a new trajectory node (the stream's rule: the
        rest of an abandoned trajectory is ignored): what it took."""
        if self.wait_tracking(5.0):
            return "tracking on"
        self.start_trajectory()
        return ("a new trajectory node: tracking again" if self.wait_tracking(60.0)
                else "a new trajectory node: NOT tracking")

    # -- one case ----------------------------------------------------------------------
    def case(self, name: str, fault, expected: str) -> dict:
        """Run ``fault`` (→ (state ok, what it found, extra figures)) on the running
        loop: the window from now, the last sample before the fault, the voltage."""
        start = self.count()
        with self.lock:  # the bag must hold every sample from 1 s before the case on
            first = int(self.blocks[0][0, K]) if self.blocks else 0
        k_start = max(first, self.last_k() - int(BAG_BEFORE_S * RATE))
        ao_writes = self.fake.ao_writes
        t_fault = time.time_ns()
        try:
            state_ok, found, extra = fault(self)
        except Exception as error:  # noqa: BLE001 - the table says so
            state_ok, found, extra = False, f"ERROR {type(error).__name__}: {str(error)[:200]}", {}
        # a case the loop survives: every sample of the case; one that ends it (or the
        # bag's recorder): every sample up to the last one before the fault
        k_fault = extra.pop("k_fault", None)
        if k_fault is None:
            k_fault = self.last_k()
        records = self.records(start)
        u = records[:, U]
        ao = self.device_voltages(ao_writes)
        both = np.concatenate([u, ao])
        finite = np.isfinite(both)
        within = bool(both.size and finite.all() and np.all((both >= self.lo) & (both <= self.hi)))
        result = {"case": name, "voltage_ok": within, "limits": [self.lo, self.hi],
                  "u_lo": float(np.nanmin(both)) if finite.any() else None,
                  "u_hi": float(np.nanmax(both)) if finite.any() else None,
                  "samples": int(u.size), "ao_values": int(ao.size),
                  "t_safe_ms": extra.pop("t_safe_ms", None),
                  "recovered": extra.pop("recovered", "yes" if state_ok else "no"),
                  "expected": expected, "state_ok": bool(state_ok), "found": found,
                  "late": int(np.sum(records[:, LATE] > 0)) if records.size else 0,
                  "run": self.name, "_window": (k_start, k_fault),
                  "_bag": extra.pop("bag", self.bag)} | extra
        self.results.append(result)
        return result

    def device_voltages(self, since_writes: int) -> np.ndarray:
        """The fake AO's values written since ``since_writes`` (its ring: the last 4096)
        and its value now."""
        from fake_daq import AO_RING

        writes = self.fake.ao_writes
        first = max(since_writes, writes - AO_RING)
        ring = np.array(self.fake.ao_ring)
        values = ring[np.arange(first, writes) % AO_RING] if writes > first else np.zeros(0)
        return np.concatenate([values, [self.fake.ao]])

    # -- the end ------------------------------------------------------------------------
    def close(self) -> None:
        for key in [k for k in self.processes if k != "recorder"] + ["recorder"]:
            if key in self.processes and self.processes[key].poll() is None:
                stop(self.processes[key], signal.SIGINT, 30)
        self.listener.close()
        for result in self.results:
            bag_check(result)


def bag_check(result: dict) -> None:
    """Every k from the case's start to its last sample before the fault in the bag."""
    from pea_stage.recording.reader import open_bag
    from pea_stage.recording.samples import fast_samples

    k0, k1 = result.pop("_window")
    path = result.pop("_bag")
    if k1 < k0:
        result.update(bag_ok=False, bag_lost="no sample before the fault")
        return
    try:
        k = fast_samples(open_bag(path))["k"].astype(np.int64)
    except Exception as error:  # noqa: BLE001
        result.update(bag_ok=False, bag_lost=f"bag unreadable: {type(error).__name__}: {error}")
        return
    wanted = np.arange(k0, k1 + 1)
    missing = np.setdiff1d(wanted, k)
    result["bag_missing"] = int(missing.size)
    result["bag_ok"] = missing.size == 0
    result["bag_lost"] = (f"{missing.size} of {wanted.size} samples, 1 s before the case "
                          f"to its fault or end (k {k0}…{k1})")


def finish(result: dict) -> dict:
    """The verdict in the row: FAILED first in the notes when a check failed."""
    failed = [what for what, ok in (("voltage", result["voltage_ok"]),
                                    ("safe state", result["state_ok"]),
                                    ("bag", result.get("bag_ok"))) if not ok]
    result["passed"] = not failed
    verdict = (f"**FAILED** ({', '.join(failed)}): " if failed else "") + \
        f"expected {result['expected']}: " + ("reached" if result["state_ok"] else "NOT reached")
    result["notes"] = f"{verdict}; {result['found']}"
    return result


# -- the faults (each: run → (state ok, found, extra)) ------------------------------------
def _stall_publisher(how: str):
    def fault(run: StageRun):
        trajectory = run.processes["trajectory"]
        before = run.count()
        trajectory.send_signal(signal.SIGSTOP if how == "stop" else signal.SIGKILL)
        time.sleep(STALL_S)
        if how == "stop":
            trajectory.send_signal(signal.SIGCONT)
        else:
            trajectory.wait(10)
        time.sleep(0.5)
        records = run.records(before)
        dry = int(np.sum(records[:, REF] == REF_DRY))
        holding = run.wait_state(REF_HOLD, 10.0)  # abandoned: held at rest, ref 1 (not dry)
        resumed_as_new = False
        if how == "stop" and not holding:  # the resumed points after a gap: a new one
            resumed_as_new = run.wait_tracking(5.0)
        log = run.tail("stage", 4000)
        abandoned = "the trajectory is abandoned" in log
        ok = dry > 0 and (holding or resumed_as_new) and abandoned and run.alive() \
            and not np.any(run.records(before)[:, FAULT])
        found = (f"{dry} samples dry (ref 2) after {PREVIEW_S:g} s of points ahead + the 0.1 s "
                 f"grace, {'abandoned' if abandoned else 'NOT abandoned'} after 1 s, then "
                 f"{'holding (ref 1)' if holding else 'NOT holding'}; no fault sample")
        if how == "stop":
            found += ("; the publisher resumed: its late points ignored, held" if holding else
                      "; the publisher resumed after a gap: a new trajectory, tracked"
                      if resumed_as_new else "; the publisher resumed: neither held nor tracked")
        # the next cases need a trajectory: a new one (a new node)
        run.start_trajectory()
        tracking = run.wait_tracking(60.0)
        found += "; a new trajectory node: tracking again" if tracking else \
            "; a new trajectory node: NOT tracking"
        return ok and tracking, found, {"recovered": "yes (held; tracks the next trajectory)"
                                        if tracking else "no"}
    return fault


def _parameter_flood(run: StageRun):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters
    from rclpy.parameter import parameter_value_to_python

    node = run.listener.node
    setter = node.create_client(SetParameters, f"/{NS}/stage/set_parameters")
    getter = node.create_client(GetParameters, f"/{NS}/stage/get_parameters")
    if not (setter.wait_for_service(timeout_sec=20) and getter.wait_for_service(timeout_sec=20)):
        return False, "no parameter services", {}

    def value(v):
        if isinstance(v, str):
            return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=v)
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v)

    name = "robust.control_bandwidth_hz"
    invalid = [(name, float("nan")), (name, -1.0), (name, float("inf")), (name, "fast"),
               ("rate_hz", 5000.0), ("u_max", 1000.0), ("safe_voltage", 5.0),
               ("robust.exponent_n", 2.0)]
    valid = [(name, v) for v in (300.0, 310.0, 318.832, 305.0)]
    before = run.count()
    calls, start, sent = [], time.monotonic(), 0
    while time.monotonic() - start < FLOOD_S:
        good = sent % 2 == 0
        pname, pvalue = valid[(sent // 2) % len(valid)] if good else invalid[(sent // 2) % len(invalid)]
        request = SetParameters.Request(parameters=[Parameter(name=pname, value=value(pvalue))])
        calls.append((good, pvalue, setter.call_async(request)))
        sent += 1
        ahead = sent / FLOOD_RATE - (time.monotonic() - start)
        if ahead > 0:
            time.sleep(ahead)
    rate = sent / (time.monotonic() - start)
    # the node's backlog: until every call is answered or none more for 5 s (a request
    # dropped by the service's queue is never answered), so that the read below comes
    # after the last set the node takes
    deadline, quiet_since, done = time.monotonic() + 120, time.monotonic(), -1
    while time.monotonic() < deadline and time.monotonic() - quiet_since < 5.0:
        now_done = sum(f.done() for _, _, f in calls)
        if now_done == len(calls):
            break
        if now_done != done:
            done, quiet_since = now_done, time.monotonic()
        time.sleep(0.1)
    answered = [(good, value, f.result().results[0]) for good, value, f in calls if f.done()]
    rate_refused = "at most one gain change"
    accepted_valid = sum(good and r.successful for good, _, r in answered)
    held_back = sum(good and not r.successful and rate_refused in r.reason
                    for good, _, r in answered)
    refused_invalid = sum((not good) and (not r.successful) and bool(r.reason)
                          for good, _, r in answered)
    wrong = sum((good and not r.successful and rate_refused not in r.reason)
                or ((not good) and r.successful) for good, _, r in answered)
    taken = [value for good, value, r in answered if good and r.successful]
    last_valid = taken[-1] if taken else run.params[name]
    future = getter.call_async(GetParameters.Request(names=[name, "rate_hz", "u_max", "safe_voltage"]))
    deadline = time.monotonic() + 10
    while not future.done() and time.monotonic() < deadline:
        time.sleep(0.02)
    now = [parameter_value_to_python(v) for v in future.result().values] if future.done() else None
    last_ok = now is not None and now[0] == last_valid
    kept = now is not None and now[1:] == [run.params["rate_hz"], run.params["u_max"], 0.0]
    records = run.records(before)
    k = records[:, K]
    contiguous = bool(k.size and np.all(np.diff(k) == 1))
    dry = int(np.sum(records[:, REF] == REF_DRY))
    tracking = run.ensure_tracking()
    ok = (wrong == 0 and kept and last_ok and not np.any(records[:, FAULT])
          and "NOT" not in tracking and run.alive())  # none lost: the bag's check
    changes = run.tail("stage", 400_000).count("gains changed: in effect from sample")
    found = (f"{sent} sets in {FLOOD_S:g} s ({rate:.0f}/s), {len(answered)} answered (the "
             f"rest dropped by the service's queue): {accepted_valid} valid taken, {held_back} "
             f"valid refused as too frequent, {refused_invalid} invalid refused with a reason, "
             f"{wrong} wrong; {changes} gain changes logged in effect; after: {name} = "
             f"{now[0] if now else '?'} (the last taken {last_valid}), read-only ones "
             f"unchanged {kept}; the campaign's listener (beside the flood) got every "
             f"sample {contiguous}; no fault "
             f"{not np.any(records[:, FAULT])}, {dry} dry (held: the executor behind on "
             f"the reference chunks); {tracking}")
    node.destroy_client(setter)
    node.destroy_client(getter)
    return ok, found, {}


def _hogs(run: StageRun):
    before, k0 = run.count(), run.last_k()
    cpus = os.cpu_count() or 2
    hog = "import time\nt=time.monotonic()+{s}\nwhile time.monotonic()<t: pass\n"
    mem = ("import time\nn={n}\nb=bytearray(n)\nfor i in range(0,n,4096): b[i]=1\n"
           "time.sleep({s})\n")
    with open("/proc/meminfo") as handle:
        available = int(re.search(r"MemAvailable:\s+(\d+)", handle.read()).group(1)) * 1024
    size = int(min(1 << 30, 0.25 * available))
    t0 = time.monotonic()
    hogs = [subprocess.Popen([sys.executable, "-c", hog.format(s=HOG_S)]) for _ in range(cpus)]
    hogs.append(subprocess.Popen([sys.executable, "-c", mem.format(n=size, s=HOG_S)]))
    for process in hogs:
        process.wait(HOG_S + 60)
    took = time.monotonic() - t0
    records = run.records(before)
    k = records[:, K]
    contiguous = bool(k.size and np.all(np.diff(k) == 1) and k[0] == k0 + 1)
    dry = int(np.sum(records[:, REF] == REF_DRY))
    tracking = run.ensure_tracking()
    ok = not np.any(records[:, FAULT]) and "NOT" not in tracking and run.alive()
    return ok, (f"{cpus} CPU hogs and {size / 2**30:.2f} GiB touched, {took:.1f} s: "
                f"{k.size} samples to the listener, every one {contiguous}, "
                f"{int(np.sum(records[:, LATE] > 0))} late (max "
                f"{1e3 * float(records[:, LATE].max(initial=0)):.1f} ms), no fault "
                f"{not np.any(records[:, FAULT])}; {dry} dry (the trajectory node, not real "
                f"time, starved: held, by design); {tracking}"), {}


def _full_disk(run: StageRun):
    from fault_ros import FLUSH_PERIOD_S
    from pea_stage.recording.reader import open_bag
    from pea_stage.recording.samples import fast_samples

    mount = run.out / f"{run.name}.tmpfs"
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={TMPFS_SIZE}", "tmpfs",
                           str(mount)], capture_output=True, text=True)
    if done.returncode != 0:
        return False, f"no tmpfs: {done.stderr.strip()[:120]}", {}
    try:
        before = run.count()
        recorder = run.start_node("recorder_tmpfs", "recorder", "-r", "__node:=recorder_tmpfs",
                                  "-p", f"output:={mount / 'bag'}", "-p", "topics:=[samples]",
                                  "-p", "stop_on_done:=false")
        code = None
        try:
            code = recorder.wait(60)
        except subprocess.TimeoutExpired:
            pass
        log = run.tail("recorder_tmpfs", 20_000)
        said = next((line for line in log.splitlines() if "No space" in line or "Errno 28" in line), "")
        failed_at = re.search(r"\] \[(\d+\.\d+)\]", said)
        try:
            k = fast_samples(open_bag(mount / "bag"))["k"].astype(np.int64)
            opens = True
        except Exception as error:  # noqa: BLE001
            k, opens = np.zeros(0, np.int64), False
            said += f"; bag unreadable: {error}"
        with run.lock:
            arrived = np.array(run.arrived[before:], np.int64)
            last_ks = np.array([b[-1, K] for b in run.blocks[before:]], np.int64)
        lost_ms, got = None, np.zeros(0, np.int64)
        if failed_at is not None and arrived.size:
            t_fail = int(float(failed_at.group(1)) * 1e9)
            got = last_ks[arrived <= t_fail]
            if got.size and k.size:
                lost_ms = (int(got[-1]) - int(k.max())) * PERIOD * 1e3
        contiguous = bool(k.size and np.all(np.diff(k) == 1))
        tracking = run.ensure_tracking()
        ok = (code == 1 and opens and contiguous and lost_ms is not None
              and "NOT" not in tracking and run.alive())
        found = (f"the tmpfs recorder exited {code} "
                 f"({said.split(']: ', 1)[-1].replace(str(mount), '<tmpfs>')[:100] or 'no ENOSPC line'}); "
                 f"its bag opens {opens} with k {int(k.min()) if k.size else '-'}…"
                 f"{int(k.max()) if k.size else '-'} contiguous {contiguous}; the last "
                 f"{lost_ms if lost_ms is None else round(lost_ms)} ms before the failed write "
                 f"not in it (flush period {FLUSH_PERIOD_S:g} s); the stage node: "
                 f"{tracking}; the campaign's recorder: the bag column")
        return ok, found, {"recovered": f"stage yes; recorder exited {code}",
                           "k_fault": int(got[-1]) if lost_ms is not None else None,
                           "tmpfs_k": [int(k.min()), int(k.max())] if k.size else None,
                           "tmpfs_lost_ms": lost_ms}
    finally:
        subprocess.run(["umount", "-l", str(mount)], capture_output=True)


def _daq_late(run: StageRun):
    before = run.count()
    at = run.fake.samples + 5000
    run.fake.late_at(flag_at=at, code_at=at + 1000)
    deadline = time.monotonic() + 30  # the listener has the samples past both
    while run.last_k() < at + 1100 and time.monotonic() < deadline:
        time.sleep(0.05)
    records = run.records(before)
    k = records[:, K]
    contiguous = bool(k.size and np.all(np.diff(k) == 1))
    flagged = int(np.sum(records[:, LATE] > 0))
    injected = records[np.isin(k, [at, at + 1000])]  # k is the device's clock index
    both = injected.shape[0] == 2 and bool(np.all(injected[:, LATE] > 0))
    tracking = run.ensure_tracking()
    ok = both and not np.any(records[:, FAULT]) and tracking == "tracking on" and run.alive()
    return ok, (f"isLate at clock {at}, −209802 at {at + 1000}: both flagged late {both} "
                f"({flagged} late in {k.size}, the others the host's), the listener got every "
                f"one {contiguous}, no fault {not np.any(records[:, FAULT])}; {tracking}"), {}


def _daq_error(run: StageRun):
    from pea_stage.backends.daqmx_c import SAMPLES_NOT_YET_AVAILABLE

    before = run.count()
    at = run.fake.samples + 5000
    run.fake.inject_error("read", SAMPLES_NOT_YET_AVAILABLE, at)
    stage = run.processes["stage"]
    try:
        code = stage.wait(30)
    except subprocess.TimeoutExpired:
        code = None
    time.sleep(0.3)
    records = run.records(before)
    last = records[-1] if records.size else None
    ended = last is not None and last[FAULT] == FAULT_DAQ
    ao = run.fake.ao
    log = run.tail("stage", 4000)
    named = str(SAMPLES_NOT_YET_AVAILABLE) in log
    k_fault = int(records[-1, K]) if records.size else -1
    ok = ended and ao == run.safe and code is not None and named
    return ok, (f"read error {SAMPLES_NOT_YET_AVAILABLE} at clock {at}: last sample k {k_fault} fault "
                f"{int(last[FAULT]) if last is not None else '-'}, AO {ao:g} V, the node exited "
                f"{code}, the code in its log {named}"), {
        "k_fault": k_fault, "t_safe_ms": 0.0 if ended and last[U] == run.safe else None,
        "recovered": "no: the node ends at the safe voltage (by design)"}


def _watch_ao(run: StageRun, until: float, period: float = 0.001) -> float | None:
    """Poll the device's AO until ``until`` (monotonic): the first time (ms from now)
    it showed the safe voltage with the watchdog expired."""
    t0, first = time.monotonic(), None
    while time.monotonic() < until:
        if first is None and run.fake.watchdog["expired"] and run.fake.ao == run.safe:
            first = 1e3 * (time.monotonic() - t0)
        time.sleep(period)
    return first


def _stop_stage(run: StageRun):
    stage = run.processes["stage"]
    k_fault = run.last_k()
    stage.send_signal(signal.SIGSTOP)
    t_safe = _watch_ao(run, time.monotonic() + STALL_S)
    held = run.fake.ao
    stage.send_signal(signal.SIGCONT)
    time.sleep(2.0)
    ao_after = run.fake.ao
    going = run.count()
    time.sleep(0.3)
    alive = run.alive() and run.count() > going
    ok = t_safe is not None and t_safe <= 1e3 * 3 * WATCHDOG_S + WATCHDOG_SLACK_MS \
        and held == run.safe \
        and ao_after == run.safe
    return ok, (f"the device's watchdog ({1e3 * WATCHDOG_S:g} ms) put the AO at {held:g} V "
                f"{'' if t_safe is None else f'{t_safe:.0f} ms '}after the stop, "
                f"{ao_after:g} V 2 s after SIGCONT (the fake ignores writes after an expiry; "
                f"real DAQmx tasks return an error: not emulated); the node publishing again "
                f"{alive}"), {"k_fault": k_fault, "t_safe_ms": t_safe,
                              "recovered": "node yes, device latched at the safe voltage"
                              if alive else "no"}


def _kill_stage(run: StageRun):
    stage = run.processes["stage"]
    k_fault = run.last_k()
    held = run.fake.ao
    stage.send_signal(signal.SIGKILL)
    t_safe = _watch_ao(run, time.monotonic() + 1.0)
    code = stage.wait(10)
    ao = run.fake.ao
    ok = t_safe is not None and t_safe <= 1e3 * 3 * WATCHDOG_S + WATCHDOG_SLACK_MS \
        and ao == run.safe
    return ok, (f"AO {held:g} V at the kill, {ao:g} V after: the device's watchdog "
                f"({1e3 * WATCHDOG_S:g} ms) {'expired' if t_safe is not None else 'DID NOT expire'}; "
                f"exit {code}"), {"k_fault": k_fault, "t_safe_ms": t_safe,
                                  "recovered": "no: the process is gone (restart)"}


def _second_node(run: StageRun):
    first = run.processes["stage"]
    k_fault = run.last_k()
    second = run.start_stage("stage_2")
    try:
        code = second.wait(SECOND_WAIT_S)
    except subprocess.TimeoutExpired:
        code = None
    log2 = run.tail("stage_2", 3000)
    if code is None:
        stop(second, signal.SIGINT, 30)
    watchdog = run.fake.watchdog["armed"]
    going = run.count()
    time.sleep(0.5)
    publishing = first.poll() is None and run.count() > going
    ok = code == 2 and publishing and watchdog
    said = next((line.split("]: ", 1)[-1] for line in log2.splitlines()
                 if "refusing" in line or "reserved" in line or "in use by" in line), "")
    opened = " loop: fast " in log2
    if code is None and opened:
        said = ("it opened the device and ran: the fake DAQmx library reserves nothing "
                "(NI-DAQmx refuses a second task on the device's lines, −50103, and the node "
                "exits 2 at open: docs/hardware.md); it reset the fake's stage under the "
                "first and, closing, disarmed the first's watchdog")
    elif code is None:
        said = f"it had not opened the device after {SECOND_WAIT_S:g} s (still starting)"
    return ok, (f"the second node {'exited ' + str(code) if code is not None else f'RAN (stopped by the campaign after {SECOND_WAIT_S:g} s)'}: "
                f"{said[:400]}; then the first publishing {publishing}, the device's "
                f"watchdog still armed {watchdog}"), {"k_fault": k_fault}


# -- the group ----------------------------------------------------------------------
CASES = [
    # (name, fault, expected safe state, ends the run)
    ("stage node: parameter flood (1000 sets/s, valid and invalid)", _parameter_flood,
     "valid gains taken (one per 0.1 s, the others refused as too frequent), invalid ones "
     "refused with a reason, read-only ones unchanged, no sample lost, no fault, tracking "
     "or held", False),
    ("stage node: reference publisher stalled (SIGSTOP 2 s)", _stall_publisher("stop"),
     "dry (ref 2), then abandoned and held at the last point (or, the publisher resumed "
     "after a gap, its points a new trajectory), no fault", False),
    ("stage node: reference publisher killed", _stall_publisher("kill"),
     "dry (ref 2), then abandoned and held at the last point, no fault", False),
    ("stage node: CPU hog and memory hog beside it", _hogs,
     "no sample lost, no fault, tracking or held", False),
    ("stage node: recorder of samples on a full disk (tmpfs 2 MB)", _full_disk,
     "the recorder exits 1 with its bag readable to its last flush, the node tracking on",
     False),
    ("stage node: DAQ late reads mid-run", _daq_late,
     "late samples counted and flagged, none lost, tracking on", False),
    ("stage node: DAQ read error mid-run", _daq_error,
     "the last sample fault 4 at the safe voltage, AO at the safe voltage, the node exits",
     True),
    ("stage node: SIGSTOP 2 s (DAQ watchdog armed)", _stop_stage,
     "AO at the safe voltage by the device's watchdog within 3 × its timeout + 100 ms", True),
    ("stage node: SIGKILL (DAQ watchdog armed)", _kill_stage,
     "AO at the safe voltage by the device's watchdog within 3 × its timeout + 100 ms", True),
    ("stage node: a second stage node on the same device", _second_node,
     "the second refused (exit 2), the first running on, its watchdog armed", True),
]


QUICK_CASES = ("stage node: DAQ late reads mid-run", "stage node: DAQ read error mid-run",
               "stage node: SIGKILL (DAQ watchdog armed)")


def stage_node_cases(out: Path, wanted, quick: bool = False) -> list[dict]:
    """The cases in CASES order (``quick``: QUICK_CASES only, two runs), a new run after
    each that ends one."""
    from fake_daq import FakeDaqBuildError, build_library

    cases = [c for c in CASES if wanted(c[0]) and (not quick or c[0] in QUICK_CASES)]
    if not cases:
        return []
    try:
        build_library()
    except FakeDaqBuildError as error:
        return [{"case": c[0], "voltage_ok": None, "passed": False,
                 "notes": f"**FAILED**: no fake DAQmx library ({str(error)[:120]})"} for c in cases]
    results, run, index = [], None, 0
    try:
        for name, fault, expected, ends in cases:
            if run is None:
                index += 1
                run = StageRun(out, f"run{index}")
                try:
                    run.start()
                except Exception as error:  # noqa: BLE001 - the case's row says so
                    run.close()
                    results.append({"case": name, "voltage_ok": None, "passed": False,
                                    "notes": f"**FAILED**: the run did not start: "
                                             f"{type(error).__name__}: {str(error)[:300]}"})
                    run = None
                    continue
            run.case(name, fault, expected)
            if ends:
                run.close()
                results += [finish(r) for r in run.results]
                run = None
    finally:
        if run is not None:
            run.close()
            results += [finish(r) for r in run.results]
    order = {c[0]: i for i, c in enumerate(CASES)}
    return sorted(results, key=lambda r: order.get(r["case"], 0))
