#!/usr/bin/env python3
"""Benchmark of the pi_gcs path: round trips through pipython against gcs_emulator.
Prints measured figures; asserts nothing.

The emulator runs in its own process (``python -m pea_stage.tools.gcs_emulator
--port 0``, the realistic stage at 10 kHz), as it would beside a plant node. Measured
in the same run, in interleaved rounds so that a loaded machine slows them alike:

* ``raw``: a bare blocking socket sending ``TSP? 1`` and reading the reply (the floor:
  loopback TCP plus the emulator; one round trip);
* ``pipython qTSP``: pipython's ``GCSCommands.qTSP`` with its default error check
  (``TSP?`` then ``ERR?``: two round trips), with pipython's own polling gateway
  (``spin``) and with the backend's ``select`` wait;
* ``pipython naive cycle``: ``qTSP`` + ``SVA`` with pipython's defaults (four round
  trips per control period);
* ``backend cycle``: ``PiGcsBackend.read()`` + ``write(u)`` of an active backend (two
  round trips: ``TSP?``, then ``SVA`` and ``ERR?`` in one packet), spin and select.

For each: calls per second (median over rounds, and the best round) and the
latency of one call (p50, p99, max over all rounds). Then the backend cycle paced on
absolute deadlines at ``--rates`` (a real-time loop with no controller and no ROS):
the rate achieved and the share of cycles that ended after their period. Together
they bound the control rate the pi_gcs path can hold on this machine.

    .venv/bin/python scripts/bench_gcs.py [--rounds 3] [--duration 2]
"""

from __future__ import annotations

import argparse
import math
import os
import re
import signal
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pea_stage.backends.pi_gcs import PiGcsBackend  # noqa: E402


def start_emulator() -> tuple[subprocess.Popen, int]:
    process = subprocess.Popen(
        [sys.executable, "-m", "pea_stage.tools.gcs_emulator", "--port", "0"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env=dict(os.environ, PYTHONPATH=str(ROOT)))
    line = process.stdout.readline()
    match = re.search(r"listening on [\d.]+:(\d+)", line)
    if not match:
        process.kill()
        raise SystemExit(f"the emulator did not start: {line!r}")
    return process, int(match.group(1))


def pipython_commands(port: int, wait: bool):
    """pipython's GCSCommands on the backend's socket class (spin: pipython's read)."""
    from pipython.pidevice.gcscommands import GCSCommands
    from pipython.pidevice.gcsmessages import GCSMessages

    from pea_stage.backends import pi_gcs_transport

    _, GCSError, _, _, PISocket, codepage = pi_gcs_transport.import_pipython()
    Socket = pi_gcs_transport.socket_class(PISocket, GCSError, codepage)
    gateway = Socket("127.0.0.1", port, connect_timeout=2.0, wait=wait)
    messages = GCSMessages(gateway)
    messages.timeout = 5000
    commands = GCSCommands(messages)
    return gateway, commands


def run_for(duration: float, call) -> list[float]:
    """Latencies (s) of ``call()`` repeated for ``duration`` s."""
    latencies = []
    clock = time.perf_counter
    end = clock() + duration
    while True:
        start = clock()
        call()
        stop = clock()
        latencies.append(stop - start)
        if stop > end:
            return latencies


def paced(call, rate_hz: float, duration: float) -> tuple[int, int, int]:
    """``call()`` once per period on absolute deadlines for ``duration`` s: (periods,
    cycles run, cycles that ended after their period). A late cycle's missed periods
    are skipped, as a real-time loop would."""
    period = 1.0 / rate_hz
    clock = time.perf_counter
    start = clock()
    deadline = start
    periods = cycles = late = 0
    end = start + duration
    while deadline < end:
        now = clock()
        if now < deadline:
            time.sleep(deadline - now)
        call()
        cycles += 1
        done = clock()
        if done > deadline + period:
            late += 1
        deadline += period
        if done > deadline:  # skip the periods already gone
            deadline += math.ceil((done - deadline) / period) * period
    periods = int(round((deadline - start) / period))
    return periods, cycles, late


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--duration", type=float, default=2.0, help="s per case and round")
    parser.add_argument("--rates", type=float, nargs="*", default=[500.0, 1000.0, 2000.0],
                        help="control rates for the paced loop, Hz")
    args = parser.parse_args()
    process, port = start_emulator()
    try:
        raw = socket.create_connection(("127.0.0.1", port))
        raw.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

        def raw_query():
            raw.sendall(b"TSP? 1\n")
            data = b""
            while not data.endswith(b"\n"):
                data += raw.recv(2048)

        setups = {}
        for mode in ("spin", "select"):
            gateway, commands = pipython_commands(port, wait=mode == "select")
            setups[f"pipython qTSP ({mode})"] = (lambda c=commands: c.qTSP(1))

            def naive(c=commands):
                c.qTSP(1)
                c.SVA("1", 1.0)
            setups[f"pipython naive cycle ({mode})"] = naive
            backend = PiGcsBackend(port=port, io_wait=mode, stall_timeout_s=None,
                                   timeout_s=5.0)
            backend.configure()
            backend.activate()

            def cycle(b=backend):
                b.read()
                b.write(1.0)
            setups[f"backend cycle ({mode})"] = cycle
            if mode == "select":
                paced_cycle = cycle
        cases = {"raw TSP? (1 round trip)": raw_query, **setups}
        rates: dict[str, list[float]] = {name: [] for name in cases}
        latencies: dict[str, list[float]] = {name: [] for name in cases}
        for _ in range(args.rounds):
            for name, call in cases.items():
                lat = run_for(args.duration, call)
                rates[name].append(len(lat) / sum(lat))
                latencies[name].extend(lat)
        baseline = statistics.median(rates["raw TSP? (1 round trip)"])
        print(f"pi_gcs round trips against gcs_emulator (own process, realistic stage at "
              f"10 kHz), {args.rounds} rounds x {args.duration:g} s, os.cpu_count() = "
              f"{os.cpu_count()}")
        print(f"{'case':38s} {'calls/s':>9s} {'best':>9s} {'vs raw':>7s} "
              f"{'p50 us':>8s} {'p99 us':>8s} {'max ms':>8s}")
        for name in cases:
            lat = sorted(latencies[name])
            median = statistics.median(rates[name])
            print(f"{name:38s} {median:9.0f} {max(rates[name]):9.0f} "
                  f"{median / baseline:7.2f} {lat[len(lat) // 2] * 1e6:8.0f} "
                  f"{lat[int(len(lat) * 0.99)] * 1e6:8.0f} {lat[-1] * 1e3:8.2f}")
        print(f"\npaced on absolute deadlines, {args.rounds} x {args.duration:g} s per "
              "rate, interleaved: the backend cycle (select), and as the baseline an empty "
              "call (what the machine's scheduler allows)")
        print(f"{'rate Hz':>8s} {'case':>14s} {'achieved Hz':>12s} {'late %':>8s} "
              f"{'cycles':>8s}")
        for rate in args.rates:
            totals = {"empty call": [0, 0], "backend cycle": [0, 0]}
            for _ in range(args.rounds):
                for name, call in (("empty call", lambda: None),
                                   ("backend cycle", paced_cycle)):
                    _, cycles, late = paced(call, rate, args.duration)
                    totals[name][0] += cycles
                    totals[name][1] += late
            for name, (cycles, late) in totals.items():
                print(f"{rate:8.0f} {name:>14s} {cycles / (args.rounds * args.duration):12.1f} "
                      f"{100.0 * late / cycles:8.2f} {cycles:8d}")
    finally:
        process.send_signal(signal.SIGTERM)
        try:
            out, _ = process.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            out = ""
        print(out.strip().splitlines()[-1] if out.strip() else "(no summary)")
        print(f"emulator exit status {process.returncode}")


if __name__ == "__main__":
    main()
