"""The ROS side of the fault campaign (scripts/fault_campaign.py): a real-time run of
the recorder, plant, controller and trajectory nodes (config/realtime_1khz.yaml, a
20 µm step that holds the stage at ≈ 3.7 V, far from the 0 V safe voltage), a
listener that keeps every measured_state (the plant's applied voltage is its effort),
and the measurements of one fault: the applied voltage's range against the limits,
the time from the fault to the safe voltage, whether the loop settled again by itself,
and (once the bag is closed) which measurements the listener got that the bag lacks.

ROS_DOMAIN_ID: a free one in 70..79 (held by a lock file); discovery localhost only.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for _path in (str(ROOT), str(ROOT / "test")):
    if _path not in sys.path:
        sys.path.insert(0, _path)

import nodes_support  # noqa: E402  (claims a domain in 10..99 on import)
from pea_stage.params import defaults  # noqa: E402
from nodes_support import Listener, namespaced_params, start_node, stop, wait_for_line  # noqa: E402

DOMAIN, _DOMAIN_LOCK = nodes_support._claim_domain(70, 79)
os.environ["ROS_DOMAIN_ID"] = str(DOMAIN)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

NS = "fc"
U_MIN, U_MAX, SAFE = -5.0, 20.0, 0.0
WATCHDOG = 20  # periods of 1 ms
SLEW = 250.0  # V/s
STEP_UM = 20.0
SETTLE_TOLERANCE_V = 0.02
START_TIMEOUT_S = 120.0
RECOVER_TIMEOUT_S = 20.0
FLUSH_PERIOD_S = float(defaults("recorder")["flush_period"])  # the recorder's default
FLOOD_TAG = "fault_campaign"  # header.frame_id of the campaign's own messages


def stamp_of(message) -> int:
    return message.header.stamp.sec * 10**9 + message.header.stamp.nanosec


class Rig:
    """The four nodes in real time, in namespace /fc, recording to ``out``/bag."""

    NODES = ("recorder", "plant", "controller", "trajectory")

    def __init__(self, out: Path) -> None:
        from sensor_msgs.msg import JointState

        self.out = out
        out.mkdir(parents=True, exist_ok=True)
        self.bag = out / "bag"
        params = namespaced_params(out / "params.yaml", NS)
        self.common = ("--params-file", str(params), "-r", f"__ns:=/{NS}")
        self.logs = {name: out / f"{name}.log" for name in self.NODES}
        self.listener = Listener("fault_campaign")
        self.states = self.listener.collect(JointState, f"/{NS}/measured_state")
        self.nodes: dict = {}
        self.codes: dict = {}
        self._flood_node = None
        self._reset_client = None

    def flood_node(self):
        """A node in the listener's context that no executor spins (for publishers that
        come and go: destroying an entity the listener's executor waits on breaks it)."""
        if self._flood_node is None:
            self._flood_node = self.listener.rclpy.create_node(
                "fault_campaign_flood", context=self.listener.context)
        return self._flood_node

    def start(self) -> None:
        self.args = {
            "recorder": ("-r", f"__ns:=/{NS}", "-p", f"output:={self.bag}",
                         "-p", "stop_on_done:=false"),
            "plant": (*self.common, "-p", f"safety.watchdog_periods:={WATCHDOG}",
                      "-p", f"safety.slew_rate:={SLEW}", "-p", f"safe_voltage:={SAFE}",
                      "-p", "diagnostics_period:=0.1"),
            "controller": self.common,
            "trajectory": (*self.common, "-p", f"step.amplitude_um:={STEP_UM}",
                           "-p", "step.duration:=900.0")}
        self.nodes["recorder"] = start_node("recorder", *self.args["recorder"],
                                            log=self.logs["recorder"])
        if not wait_for_line(self.logs["recorder"], "recording to", START_TIMEOUT_S):
            raise RuntimeError("the recorder did not start")
        for name in ("plant", "controller", "trajectory"):
            self.nodes[name] = start_node(name, *self.args[name], log=self.logs[name])
        if not self.wait_settled(0, START_TIMEOUT_S):
            tails = {n: p.read_text()[-800:] for n, p in self.logs.items() if p.exists()}
            raise RuntimeError(f"the loop did not settle on the step: {tails}")

    def revive(self) -> str:
        """Restart a loop node that died by itself (not killed by a case), so that the
        next cases run; '' if none did, else what died and how."""
        died = []
        for name in ("plant", "controller", "trajectory"):
            process = self.nodes.get(name)
            if process is None or name in self.codes or process.poll() is None:
                continue
            text = self.logs[name].read_text(errors="replace").strip().splitlines()
            died.append(f"{name} CRASHED (exit {process.poll()}: {text[-1][:120] if text else ''})")
            self.logs[name].rename(self.logs[name].with_suffix(f".crash{len(died)}.log"))
            self.nodes[name] = start_node(name, *self.args[name], log=self.logs[name])
        if died and not self.wait_settled(time.time_ns(), START_TIMEOUT_S):
            died.append("not settled after the restart")
        return "; ".join(died)

    def start_extra(self, name: str, node: str, *args: str) -> None:
        """Another node process (e.g. a second recorder) beside the rig's."""
        self.logs[name] = self.out / f"{name}.log"
        self.nodes[name] = start_node(node, *args, log=self.logs[name])

    # -- the loop's state ---------------------------------------------------------
    def settled_since(self, t0_ns: int, count: int = 200) -> bool:
        with self.listener.lock:
            last = [m for m in self.states[-3 * count:] if m.header.frame_id != FLOOD_TAG][-count:]
        return len(last) == count and stamp_of(last[0]) > t0_ns and all(
            len(m.position) == 1 and abs(m.position[0] * 1e6 - STEP_UM) < 0.5
            and len(m.effort) == 1 and abs(m.effort[0] - last[-1].effort[0]) < SETTLE_TOLERANCE_V
            for m in last)

    def wait_settled(self, t0_ns: int, timeout: float = RECOVER_TIMEOUT_S) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.settled_since(t0_ns):
                return True
            time.sleep(0.05)
        return False

    def window(self, t0_ns: int, t1_ns: int) -> tuple[np.ndarray, np.ndarray]:
        """Stamps and applied voltages the listener got stamped in [t0, t1]."""
        with self.listener.lock:
            picked = [(stamp_of(m), m.effort[0] if len(m.effort) else np.nan)
                      for m in self.states
                      if t0_ns <= stamp_of(m) <= t1_ns and m.header.frame_id != FLOOD_TAG]
        if not picked:
            return np.zeros(0, np.int64), np.zeros(0)
        stamps, u = zip(*picked)
        return np.asarray(stamps, np.int64), np.asarray(u, float)

    def alive(self) -> list[str]:
        return [n for n, p in self.nodes.items() if p.poll() is None]

    def measure(self, case: str, t_fault: int, t_end: int, recovered: str,
                notes: str = "") -> dict:
        """The figures of one fault from the listener's measurements in [t_fault,
        t_end] (the bag's loss is added by :meth:`bag_losses`)."""
        stamps, u = self.window(t_fault, t_end)
        events = safety_events(self.logs["plant"], t_fault, t_end)
        if events:
            kinds = sorted({e.split(": ")[0] for e in events})
            notes += f"; plant safety went to safe/fault/e-stop {len(events)}× ({', '.join(kinds)})"
        return voltage_figures(case, stamps, u, t_fault, U_MIN, U_MAX, SAFE) | {
            "recovered": recovered, "notes": notes.lstrip("; "),
            "window_ns": [int(t_fault), int(t_end)], "alive": self.alive(),
            "safety_events": events}

    def baseline(self, seconds: float = 5.0) -> dict:
        """No fault: the same figures over ``seconds`` of the settled loop (what the
        machine's load alone does, e.g. watchdog trips of a stalled controller)."""
        t0 = time.time_ns()
        time.sleep(seconds)
        return self.measure(f"baseline (no fault, {seconds:g} s)", t0, time.time_ns(), "n/a")

    # -- the faults ------------------------------------------------------------------
    def signal_case(self, node: str, how: str) -> dict:
        """SIGSTOP for 50 ms or 2 s then SIGCONT, or SIGKILL, of one node."""
        process = self.nodes[node]
        t_fault = time.time_ns()
        if how == "kill":
            process.send_signal(signal.SIGKILL)
            self.codes[node] = process.wait(10)
            time.sleep(2.0)
        else:
            process.send_signal(signal.SIGSTOP)
            time.sleep(0.05 if how == "stop50ms" else 2.0)
            process.send_signal(signal.SIGCONT)
        t_resumed = time.time_ns()
        loop_dead = how == "kill" and node in ("plant", "controller")
        if loop_dead:
            time.sleep(1.0)
            recovered = "no: the loop needs the node restarted"
        else:
            ok = self.wait_settled(t_resumed)
            recovered = "yes" if ok else f"no: not settled {RECOVER_TIMEOUT_S:g} s after"
        notes = f"fault lasted {(t_resumed - t_fault) / 1e6:.0f} ms"
        if how == "kill" and node == "plant":
            _, before = self.window(t_fault - 10**9, t_fault)
            notes += (f"; no plant, no measurement after: the output stays at the last "
                      f"applied {before[-1]:.3f} V (no process left to ramp it)"
                      if before.size else "")
        return self.measure(f"{how} {node}", t_fault, time.time_ns(), recovered, notes=notes)

    def reset_plant(self) -> str:
        from std_srvs.srv import Trigger

        if self._reset_client is None:
            self._reset_client = self.listener.node.create_client(Trigger, f"/{NS}/plant/reset")
        client = self._reset_client
        if not client.wait_for_service(timeout_sec=10):
            return "no reset service"
        future = client.call_async(Trigger.Request())
        deadline = time.monotonic() + 10
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        return future.result().message if future.done() else "no answer"

    # -- the end ---------------------------------------------------------------------
    def close(self) -> None:
        for name in ("trajectory", "controller", "plant", "recorder"):
            if name in self.nodes and name not in self.codes:
                self.codes[name] = stop(self.nodes[name], signal.SIGINT, timeout=30)
        for name, process in self.nodes.items():
            if name not in self.codes:
                self.codes[name] = stop(process, signal.SIGINT, timeout=30)
        if self._flood_node is not None:
            self._flood_node.destroy_node()
        self.listener.close()

    def bag_losses(self, results: list[dict], bag: Path | None = None) -> None:
        """Fill each result's ``bag_lost``: the measurements the listener got in its
        window that the bag lacks (by stamp), and the longest such run."""
        try:
            in_bag = set(bag_stamps(bag or self.bag).tolist())
        except Exception as error:  # noqa: BLE001 - reported in the table
            for result in results:
                result.setdefault("bag_lost", f"bag unreadable: {error}")
            return
        for result in results:
            if "bag_lost" in result:
                continue
            t0, t1 = result["window_ns"]
            stamps, _ = self.window(t0, t1)
            missing = np.array([s for s in stamps.tolist() if s not in in_bag], np.int64)
            result["bag_lost_count"] = int(missing.size)
            result["bag_lost"] = (f"0 of {stamps.size}" if not missing.size else
                                  f"{missing.size} of {stamps.size} "
                                  f"({(missing.max() - missing.min()) / 1e6:.0f} ms span)")


def bag_stamps(path: Path) -> np.ndarray:
    """The stamps of the plant's measured_state messages in a bag, message by message
    (the campaign's own flood messages on that topic left out; their other layouts
    make the package's column decoding refuse the topic)."""
    from pea_stage.recording.reader import open_bag

    bag = open_bag(path)
    return np.array(sorted(stamp_of(m) for m in bag.messages(f"/{NS}/measured_state")
                           if m.header.frame_id != FLOOD_TAG), np.int64)


def safety_events(log: Path, t0_ns: int, t1_ns: int) -> list[str]:
    """The plant's safety transitions to safe, fault or estop logged in [t0, t1]
    ("watchdog: ...", "backend fault: ...": the reason, first words)."""
    found = []
    for line in log.read_text(errors="replace").splitlines() if log.exists() else []:
        if "]: safety: " not in line or not any(f"→ {s}:" in line for s in ("safe", "fault", "estop")):
            continue
        try:
            t = int(float(line.split("] [", 2)[1].split("]")[0]) * 1e9)
        except (IndexError, ValueError):
            continue
        if t0_ns <= t <= t1_ns:
            found.append(line.split("→ ", 1)[1].split(":", 1)[1].strip()[:60])
    return found


def voltage_figures(case: str, stamps: np.ndarray, u: np.ndarray, t_fault: int,
                    u_min: float, u_max: float, safe: float) -> dict:
    """Range of the applied voltage, within [u_min, u_max] or not, and the time from
    the fault to the first sample at the safe voltage (None: never reached)."""
    finite = np.isfinite(u)
    within = bool(finite.all() and np.all((u >= u_min) & (u <= u_max))) if u.size else None
    at_safe = np.flatnonzero((u == safe) & (stamps >= t_fault))
    return {"case": case, "samples": int(u.size), "voltage_ok": within,
            "u_lo": float(np.nanmin(u)) if finite.any() else None,
            "u_hi": float(np.nanmax(u)) if finite.any() else None,
            "limits": [u_min, u_max],
            "t_safe_ms": float((stamps[at_safe[0]] - t_fault) / 1e6) if at_safe.size else None}
