"""Helpers for the ROS node tests: isolated domain, node processes, a listener node.

Every test process gets its own ROS_DOMAIN_ID and localhost-only discovery, so
parallel runs and other suites on the machine do not cross-talk: the domain is held
by an exclusive lock on a file in the temp directory for the life of the process
(two pytest processes whose pids agree mod 90 used to share a domain).
Nodes run from the source tree (``python -m pea_stage.nodes.NAME``, cwd = the repo).
"""

from __future__ import annotations

import fcntl
import os
import re
import signal
import tempfile
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _claim_domain(first: int = 10, last: int = 99) -> tuple[int, object]:
    """An unused ROS_DOMAIN_ID in [first, last] and the open lock file that holds it."""
    span = last - first + 1
    for k in range(span):
        domain = first + (os.getpid() + k) % span
        lock = open(Path(tempfile.gettempdir()) / f"pea_stage_ros_domain_{domain}.lock", "w")
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        return domain, lock
    raise RuntimeError(f"no free ROS_DOMAIN_ID in [{first}, {last}]: {span} test processes hold them")


# 10..99: below the ephemeral ports. The lock is released when the process exits.
_DOMAIN, _DOMAIN_LOCK = _claim_domain()
os.environ["ROS_DOMAIN_ID"] = str(_DOMAIN)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "0")


PERIOD = 1e-4  # s, the 10 kHz lockstep presets
SCRIPT_HANG_S = 3600  # a script still running after this long is hung, however loaded
COMPLEX_INITIAL = ("plant:initial_position_um:=5.0", "plant:initial_velocity_um_s:=-2.0")


def script_module(name: str):
    """scripts/<name>.py imported as a module (the benchmark scripts the tests reuse)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def relative(a, b):
    return abs(a - b) / max(abs(b), 1e-300)


def node_env() -> dict:
    env = dict(os.environ, PYTHONUNBUFFERED="1", RCUTILS_COLORIZED_OUTPUT="0")
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


SHORT_LEASE_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="short_lease" is_default_profile="true">
    <rtps><builtin><discovery_config>
      <leaseDuration><sec>1</sec></leaseDuration>
      <leaseAnnouncement><nanosec>250000000</nanosec></leaseAnnouncement>
    </discovery_config></builtin></rtps>
  </participant>
</profiles>
"""


def short_lease_env(directory: Path) -> dict:
    """node_env() for a process the test kills with SIGKILL: its Fast DDS participant
    announces a 1 s lease (the default is 20 s), so the others drop it from the graph
    within about a second instead of twenty (the profile is written to ``directory``)."""
    profile = directory / "short_lease.xml"
    profile.write_text(SHORT_LEASE_PROFILE)
    return dict(node_env(), FASTDDS_DEFAULT_PROFILES_FILE=str(profile))


def quiet_env() -> dict:
    """No progress display: stderr holds only what the tests check."""
    return dict(node_env(), PEA_STAGE_PROGRESS="off")


def start_node(name: str, *ros_args: str, ignore_sigint: bool = False,
               log: Path | None = None, nice: int = 0) -> subprocess.Popen:
    """Start ``pea_stage.nodes.<name>`` with ``--ros-args`` + ros_args."""
    def preexec():
        if ignore_sigint:  # what a node started with & from a script inherits
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        if nice:
            try:
                os.nice(nice)
            except PermissionError:  # a raise needs root (CAP_SYS_NICE): left as it is
                pass
    out = open(log, "w") if log else subprocess.PIPE  # noqa: SIM115
    return subprocess.Popen(
        [sys.executable, "-m", f"pea_stage.nodes.{name}", "--ros-args", *ros_args],
        cwd=ROOT, env=node_env(), stdout=out, stderr=subprocess.STDOUT, text=True,
        preexec_fn=preexec)


def namespaced_params(path: Path, ns: str, preset: str = "realtime_1khz") -> Path:
    """``config/<preset>.yaml`` with its node sections moved into the namespace ``ns``
    (no leading slash), written to ``path`` (as scripts/run_experiment.sh does)."""
    text = (ROOT / "config" / f"{preset}.yaml").read_text()
    path.write_text(re.sub(r"^(plant|controller|trajectory):", rf"/{ns}/\1:", text,
                           flags=re.M))
    return path


def gain_line(text: str, name: str) -> str:
    """The line of a params file's ``text`` that sets the gain ``name`` (e.g. "ki")."""
    return re.search(rf"^ +{name}: .*$", text, re.MULTILINE).group(0)


def set_gain(text: str, name: str, value: str) -> str:
    """``text`` with the gain ``name`` set to ``value``, whatever the committed value."""
    line = gain_line(text, name)
    return text.replace(line, line.split(":")[0] + f": {value}")


def wait_for_line(path: Path, text: str, timeout: float = 30.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text(errors="replace"):
            return True
        time.sleep(0.05)
    return False


def run_experiment(out: Path, preset: str, *params: str, experiment: str | None = None,
                   namespace: str | None = None, timeout: float = 300,
                   bag: Path | None = None, reference_bag: Path | None = None,
                   ) -> subprocess.CompletedProcess:
    cmd = [str(ROOT / "scripts" / "run_experiment.sh"), "-p", preset, "-o", str(out),
           "-t", str(int(timeout))]
    if bag is not None:
        cmd += ["-r", str(bag)]
    if reference_bag is not None:
        cmd += ["-y", str(reference_bag)]
    if experiment:
        cmd += ["-e", experiment]
    if namespace:
        cmd += ["-n", namespace]
    for p in params:
        cmd += ["-s", p]
    env = dict(node_env(), PYTHON=sys.executable)
    # ``timeout`` is the script's: seconds without progress (a slow run on a loaded
    # machine goes on, a stuck one stops). The bound here only catches a hung script.
    result = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True,
                            timeout=max(timeout + 30, SCRIPT_HANG_S))
    if result.returncode != 0:  # the nodes' logs end in the temp dir: keep their tails
        result.stderr += logs_tail(out)
    return result


def logs_tail(directory: Path, lines: int = 60) -> str:
    """The last ``lines`` of each ``*.log`` in ``directory``: what a failed run's nodes
    printed (an exit bound's thread stacks among them), for an assertion message that
    outlives the test's temp dir."""
    parts = []
    for log in sorted(Path(directory).glob("*.log")):
        text = log.read_text(errors="replace").splitlines()[-lines:]
        parts.append(f"\n--- {log.name} (last {len(text)} lines)\n" + "\n".join(text))
    return "".join(parts)


def load_samples(path: Path) -> dict[str, np.ndarray]:
    data = np.genfromtxt(path, delimiter=",", names=True)
    out = {name: np.atleast_1d(data[name]) for name in data.dtype.names}
    with open(path) as handle:  # stamps exactly (float64 would round large ns values)
        next(handle)
        lines = handle.readlines()
    out["stamp_ns"] = np.array([int(line.split(",", 1)[0]) for line in lines])
    if "wall_ns" in out:
        out["wall_ns"] = np.array([int(line.rsplit(",", 1)[1]) for line in lines])
    return out


class Listener:
    """An rclpy node in the test process, spun in a background thread."""

    def __init__(self, name: str = "test_listener") -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.lock = threading.Lock()
        self._clients: dict = {}  # service name → (client, has had a response)
        self._running = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self._running and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # noqa: BLE001 - shutting down
                if not self._running:
                    return
                raise

    def collect(self, msg_type, topic: str, qos=10) -> list:
        messages: list = []

        def keep(msg):
            with self.lock:
                messages.append(msg)
        self.node.create_subscription(msg_type, topic, keep, qos)
        return messages

    def wait(self, predicate, timeout: float = 20.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if predicate():
                    return True
            time.sleep(0.02)
        with self.lock:
            return predicate()

    def call(self, srv_type, service: str, request, *, idempotent: bool = True,
             timeout: float = 20.0):
        """The response of ``service`` to ``request``; AssertionError naming the service
        when none comes within ``timeout`` s. One client per service, kept.

        Fast DDS drops a response when the server has not yet matched the client's
        response reader (it waits 100 ms; on a loaded machine discovery takes longer),
        and wait_for_service does not wait for that match. So a new client's first
        request is sent again after 2 s without a response when ``idempotent`` (a
        request that may be applied twice); otherwise it goes once, 1 s after the
        service is found. A client that had a response is matched: no resend."""
        client, answered = self._clients.get(service, (None, False))
        if client is None:
            client = self.node.create_client(srv_type, service)
        deadline = time.monotonic() + timeout
        if not answered:
            assert client.wait_for_service(timeout_sec=timeout), f"no service {service}"
            if not idempotent:
                time.sleep(1.0)
        resend_s = 2.0 if idempotent and not answered else timeout
        while time.monotonic() < deadline:
            future = client.call_async(request)
            resend = min(time.monotonic() + resend_s, deadline)
            while not future.done() and time.monotonic() < resend:
                time.sleep(0.01)
            if future.done():
                self._clients[service] = (client, True)
                return future.result()
            client.remove_pending_request(future)
        self._clients[service] = (client, False)
        raise AssertionError(f"no response from {service} in {timeout:g} s")

    def close(self) -> None:
        self._running = False
        self._thread.join(2.0)
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


def stop(process: subprocess.Popen, sig=signal.SIGTERM, timeout: float = 5.0) -> int:
    if process.poll() is None:
        process.send_signal(sig)
    try:
        return process.wait(timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
        return -9
