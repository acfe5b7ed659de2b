"""First open-loop check of a PI controller through the ``pi_gcs`` backend (or of the
emulator): identify, read the limits, watch the sensor, optionally one voltage step.

    pi_gcs_check [--host 127.0.0.1] [--port 50000] [--serial-port DEV --baudrate 115200]
                 [--axis 1] [--channel 1] [--sensor-query TSP?] [--timeout-s 0.25]
                 [--safe-voltage-v 0] [--step-v V] [--hold-s 1.0]
                 [--analog-control CHANNEL]

Prints the controller's identity, its voltage limits and travel range, then 0.2 s of
sensor readings (mean and RMS: the noise floor). With ``--step-v`` it switches the
servo off (``SVO axis 0``), applies the safe voltage, then ``V`` for ``--hold-s``
seconds, prints the position before and after and the apparent gain (µm/V), and
returns to the safe voltage. With ``--analog-control CHANNEL`` it instead makes the
controller's analog input ``CHANNEL`` the axis's control source (E-727 parameter
0x06000500, in volatile memory; 0: none, back to GCS voltages), with the servo off,
and prints what the controller reads back (SPA?, the power-on value SEP?, SVO?); see
docs/hardware.md. Without either nothing is written to the controller. Exit status 0:
done; 1: the controller reported a fault (or read back something else); 2: it cannot
be reached or configured, pipython is missing, or an argument is invalid.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time

from ..backends.errors import BackendFault, BackendUnavailable
from ..backends.pi_gcs import PiGcsBackend
from ..backends.pi_gcs_options import SENSOR_QUERIES, PiGcsOptions
from ..core.errors import ParameterError


def _sample(backend: PiGcsBackend, duration: float) -> list[float]:
    values = []
    end = time.monotonic() + duration
    while time.monotonic() < end:
        values.append(backend.read().position)
        time.sleep(0.005)
    return values


def _describe(values: list[float]) -> str:
    mean = statistics.fmean(values)
    rms = math.sqrt(statistics.fmean([(v - mean) ** 2 for v in values]))
    return f"{mean:.4f} µm (RMS {rms * 1000:.2f} nm over {len(values)} readings)"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pi_gcs_check", description=__doc__.split("\n\n")[0])
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=50000)
    parser.add_argument("--serial-port", default=None, help="RS-232 instead of TCP")
    parser.add_argument("--baudrate", type=int, default=115200)
    parser.add_argument("--axis", default="1")
    parser.add_argument("--channel", type=int, default=1)
    parser.add_argument("--sensor-query", default="TSP?", choices=SENSOR_QUERIES)
    parser.add_argument("--timeout-s", type=float, default=0.25)
    parser.add_argument("--safe-voltage-v", type=float, default=0.0)
    parser.add_argument("--step-v", type=float, default=None,
                        help="apply this voltage for --hold-s (default: write nothing)")
    parser.add_argument("--hold-s", type=float, default=1.0)
    parser.add_argument("--analog-control", type=int, default=None, metavar="CHANNEL",
                        help="make analog input CHANNEL the axis's control source, servo "
                             "off (0: none); not with --step-v")
    return parser


def _options(args) -> PiGcsOptions:
    """The backend's options from the arguments; ParameterError if one is invalid."""
    options = PiGcsOptions(host=args.host, port=args.port, serial_port=args.serial_port,
                           baudrate=args.baudrate, axis=args.axis, channel=args.channel,
                           sensor_query=args.sensor_query, timeout_s=args.timeout_s,
                           safe_voltage_v=args.safe_voltage_v, stall_timeout_s=None)
    if not (math.isfinite(args.hold_s) and 0 < args.hold_s <= 600):
        raise ParameterError("--hold-s", args.hold_s, "a time in (0, 600] s")
    return options


def _analog_control(backend: PiGcsBackend, channel: int) -> int:
    """Make analog input ``channel`` the control source and print what is read back."""
    control = backend.set_analog_control(channel)
    source = f"analog input {control.channel}" if control.channel else "none (SVA)"
    print(f"axis {control.axis}: control source {source} (SPA? 0x06000500 = "
          f"{control.channel}; power-on value SEP? = {control.power_on}); servo "
          f"{'on' if control.servo else 'off'}")
    if control.channel != channel or control.servo:
        print(f"pi_gcs_check: the controller reads back {control}, expected "
              f"channel {channel} with the servo off", file=sys.stderr)
        return 1
    return 0


def _step(backend: PiGcsBackend, info, options: PiGcsOptions, step_v: float,
          hold_s: float) -> int:
    """The voltage step: the position before and after, the apparent gain."""
    if not info.u_min <= step_v <= info.u_max:
        print(f"pi_gcs_check: --step-v {step_v} V is outside the controller's "
              f"limits [{info.u_min:g}, {info.u_max:g}] V", file=sys.stderr)
        return 2
    backend.activate()
    before = _sample(backend, 0.2)
    backend.write(step_v)
    _sample(backend, hold_s)
    after = _sample(backend, 0.2)
    backend.deactivate()
    du = step_v - options.safe_voltage_v
    dx = statistics.fmean(after) - statistics.fmean(before)
    print(f"at {options.safe_voltage_v:g} V: {_describe(before)}")
    print(f"at {step_v:g} V after {hold_s:g} s: {_describe(after)}")
    if du:
        print(f"apparent gain: {dx / du:.4f} µm/V; back at {options.safe_voltage_v:g} V")
    return 0


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.analog_control is not None and (args.step_v is not None
                                            or args.analog_control < 0):
        parser.error("--analog-control takes a channel >= 0 and goes without --step-v")
    try:
        options = _options(args)
    except ParameterError as error:
        print(f"pi_gcs_check: {error}", file=sys.stderr)
        return 2
    backend = PiGcsBackend(options)
    try:
        info = backend.configure()
        print(f"controller: {info.description}")
        print(f"voltage limits (VMI?/VMA?): {info.u_min:g} .. {info.u_max:g} V; travel "
              f"(TMN?/TMX?): {info.position_min:g} .. {info.position_max:g} µm")
        if args.analog_control is not None:
            return _analog_control(backend, args.analog_control)
        print(f"sensor at rest: {_describe(_sample(backend, 0.2))}")
        if args.step_v is not None:
            return _step(backend, info, options, args.step_v, args.hold_s)
    except BackendUnavailable as error:
        print(f"pi_gcs_check: {error}", file=sys.stderr)
        return 2
    except BackendFault as error:
        print(f"pi_gcs_check: fault: {error}", file=sys.stderr)
        return 1
    finally:
        backend.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
