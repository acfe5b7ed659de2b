"""An emulated PI piezo controller (GCS 2 over TCP) to try the ``pi_gcs`` path with no
hardware.

    gcs_emulator [--port 50000] [--bind 127.0.0.1] [--stage realistic] [--rate-hz 10000]
                 [--voltage-limits LOW HIGH] [--servo-off] [--admin-port N]
                 [--log-csv FILE] [--delay-ms MS] [--garbage] [--stall] [--error CODE]
                 [--fault KIND[=VALUE]@START[+DURATION] ...] [--sched-fifo PRIORITY]

Serves one axis ("1", sensor and piezo channel 1) over the stage preset ``--stage``
integrated in real time at ``--rate-hz``; bound to 127.0.0.1 (loopback only) unless
``--bind ADDRESS`` says otherwise (``--host``: the same option). Prints one line when
it listens (the ports, useful with ``--port 0``), and a summary when it stops; SIGINT
and SIGTERM stop it with exit status 0. Exit status 2: bad arguments, an unknown stage
preset, or a port it cannot listen on.

Faults: ``--delay-ms``, ``--garbage``, ``--stall``, ``--error`` are on from the start;
``--fault`` schedules one, its times in s after the first client connected
(``drop@5+1``: connections dropped 5 s in, for 1 s; ``delay_ms=200@3+2``;
``error=302@4``: every ERR? answers 302 from 4 s on; ``stall@2+1``).
With ``--admin-port`` (0: any free port) faults also change at run time: connect and
send lines such as ``fault delay_ms=200``, ``fault drop``, ``error_once 302``,
``clear``, ``status``, ``voltages 0 100`` (one reply line each; see
:meth:`pea_stage.backends.gcs_emulator.GcsEmulator.admin`).
``--log-csv`` writes every voltage received (t_s, axis, voltage_v, accepted).
``--sched-fifo`` runs every connection's thread and the integration thread SCHED_FIFO
at that priority (needs CAP_SYS_NICE), so a loaded machine delays its replies less.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from ..backends.gcs_emulator import DEFAULT_PORT, LOOPBACK, GcsEmulator
from ..backends.gcs_faults import Faults, parse_fault_spec
from ..core.errors import ParameterError
from ..stages import StageError
from .argtypes import tcp_port

LOOPBACKS = ("127.0.0.1", "localhost", "::1")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gcs_emulator", description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--port", type=tcp_port, default=DEFAULT_PORT,
                        help="TCP port (default %(default)s; 0: any free port)")
    parser.add_argument("--bind", "--host", dest="bind", default=LOOPBACK, metavar="ADDRESS",
                        help="address to listen on (default %(default)s, loopback only; "
                             "0.0.0.0: every interface)")
    parser.add_argument("--stage", default="realistic",
                        help="stage preset name or YAML path (default %(default)s)")
    parser.add_argument("--rate-hz", type=float, default=10_000.0,
                        help="integration rate of the stage, Hz (default %(default)s)")
    parser.add_argument("--voltage-limits", type=float, nargs=2, metavar=("LOW", "HIGH"),
                        help="VMI?/VMA? soft limits, V (default: the preset's amplifier "
                             "limits)")
    parser.add_argument("--servo-off", action="store_true",
                        help="start with the servo off (default: on, as many controllers)")
    parser.add_argument("--admin-port", type=tcp_port, default=None,
                        help="port for run-time fault commands (0: any free port)")
    parser.add_argument("--log-csv", default=None, help="write every voltage received here")
    parser.add_argument("--delay-ms", type=float, default=0.0, help="delay every reply, ms")
    parser.add_argument("--garbage", action="store_true", help="garble every reply")
    parser.add_argument("--stall", action="store_true", help="freeze TSP?/POS?")
    parser.add_argument("--error", type=int, default=0,
                        help="every ERR? answers this GCS error code")
    parser.add_argument("--fault", action="append", default=[], metavar="SPEC",
                        help="KIND[=VALUE]@START[+DURATION], s after the first connection")
    parser.add_argument("--sched-fifo", type=int, default=0, metavar="PRIORITY",
                        help="the emulator's threads under SCHED_FIFO at this priority "
                             "(0: off)")
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        faults = Faults(delay_ms=args.delay_ms, garbage=args.garbage, stall=args.stall,
                        error=args.error)
        schedule = tuple(parse_fault_spec(spec) for spec in args.fault)
        emulator = GcsEmulator(args.stage, bind=args.bind, port=args.port,
                               rate_hz=args.rate_hz,
                               limits=tuple(args.voltage_limits) if args.voltage_limits
                               else None,
                               servo_on=not args.servo_off, faults=faults, schedule=schedule,
                               csv_path=args.log_csv, admin_port=args.admin_port,
                               sched_fifo_priority=args.sched_fifo)
        emulator.start()
    except (ParameterError, StageError) as error:
        print(f"gcs_emulator: {error}", file=sys.stderr)
        return 2
    except OSError as error:
        print(f"gcs_emulator: cannot listen on {args.bind}:{args.port} or write "
              f"{args.log_csv}: {error}", file=sys.stderr)
        return 2

    stop = threading.Event()

    def request_stop(signum, frame):  # noqa: ARG001 - the signal handler's signature
        stop.set()

    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        host, port = emulator.address
        device = emulator.controller
        admin = emulator.admin_address
        line = (f"gcs_emulator: listening on {host}:{port}"
                + (f"; admin on {admin[0]}:{admin[1]}" if admin else "")
                + f"; stage {device.stage_name} at {device.rate_hz:g} Hz; voltage limits "
                  f"[{device.vmin:g}, {device.vmax:g}] V; servo {'on' if device.servo else 'off'}")
        if emulator.faults.active():
            line += f"; faults {emulator.faults.active()}"
        print(line, flush=True)
        if args.bind not in LOOPBACKS:
            print(f"gcs_emulator: note: listening on {args.bind}, beyond this machine",
                  file=sys.stderr, flush=True)
        while not stop.wait(0.2):
            pass
    finally:
        emulator.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    print(f"gcs_emulator: stopped after {device.now():.1f} s: {emulator.connections_total} "
          f"connection(s), {emulator.voltage_count} voltage(s) received "
          f"({emulator.voltages_refused} refused), {device.skipped_s:.3f} s of stage time "
          f"skipped; analog control input {device.analog_control or 'off'}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
