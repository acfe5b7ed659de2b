"""The NI-DAQmx C calls a fast loop needs and nidaqmx-python does not expose as such.

A hardware-timed single-point loop calls, per sample, ``DAQmxWaitForNextSampleClock``,
``DAQmxReadAnalogScalarF64`` and ``DAQmxWriteAnalogScalarF64`` (and, with the
hardware watchdog armed, ``DAQmxControlWatchdogTask`` to reset its timer). This module
loads NI's C library by name (``libnidaqmx.so``; the environment variable
``PEA_STAGE_DAQMX_LIBRARY`` names another file, e.g. the tests' fake) and gives:

* :class:`Daqmx`: ctypes prototypes with NIDAQmx.h's signatures (int32, uInt32,
  float64, bool32 = uInt32, TaskHandle = void*) for making the tasks, each call
  checked: a negative status raises :class:`DaqmxError` naming the call, the code and
  ``DAQmxGetExtendedErrorInfo``'s text;
* :class:`HwTimedChain`: one AI and one AO voltage channel, hardware-timed single
  point on the AI task's sample clock, and optionally the watchdog timer task whose AO
  expiration state is the safe voltage;
* numba intrinsics (:func:`wait_for_next_sample_clock`, :func:`read_analog_scalar`,
  :func:`write_analog_scalar`, :func:`control_watchdog`, :func:`extended_error_info`)
  that emit a call to the C symbol by name from compiled code, like
  :mod:`~pea_stage.backends.rt_clock`. The symbol resolves in the process once the
  library is loaded with ``llvmlite.binding.load_library_permanently``, which
  :class:`Daqmx` does; the compiled loop then has no function address baked in, so
  numba can cache it on disk (a ctypes function object would make it uncacheable and
  tie it to one library). A handle is passed as an int64, a pointer argument as a
  one-element numpy array.

Not run against NI hardware or NI's driver (none here): tested against a fake
library (test/fake_daqmx).
"""

from __future__ import annotations

import ctypes
import os
from dataclasses import dataclass

from .errors import BackendFault, BackendUnavailable
from .nidaqmx_backend import LATE_ERRORS
from ..core.jit import key_numba_cache

LIBRARY_ENV = "PEA_STAGE_DAQMX_LIBRARY"
DEFAULT_LIBRARY = "libnidaqmx.so"

# NIDAQmx.h values
VAL_CFG_DEFAULT = -1
VAL_VOLTS = 10348
VAL_VOLTAGE = 10322            # an AO expiration state's output type
VAL_RISING = 10280
VAL_HW_TIMED_SINGLE_POINT = 12522
VAL_RESET_TIMER = 0            # DAQmxControlWatchdogTask actions
VAL_CLEAR_EXPIRATION = 1
# status codes (nidaqmx's error_codes)
SAMPLES_NOT_YET_AVAILABLE = -200284
WAIT_MISSED_SAMP_CLK = -209802          # WAIT_FOR_NEXT_SAMP_CLK_DETECTED_MISSED_SAMP_CLK
WAIT_MISSED_3_OR_MORE_SAMP_CLKS = -209803
READ_NOT_COMPLETE_BEFORE_SAMP_CLK = -209800
WRITE_NOT_COMPLETE_BEFORE_SAMP_CLK = -209801
LATE_CODES = tuple(LATE_ERRORS)

int32, uInt32, uInt64, float64 = ctypes.c_int32, ctypes.c_uint32, ctypes.c_uint64, ctypes.c_double
bool32, TaskHandle = ctypes.c_uint32, ctypes.c_void_p
_str = ctypes.c_char_p
PROTOTYPES = {
    "DAQmxCreateTask": (_str, ctypes.POINTER(TaskHandle)),
    "DAQmxCreateAIVoltageChan": (TaskHandle, _str, _str, int32, float64, float64, int32, _str),
    "DAQmxCreateAOVoltageChan": (TaskHandle, _str, _str, float64, float64, int32, _str),
    "DAQmxCfgSampClkTiming": (TaskHandle, _str, float64, int32, int32, uInt64),
    "DAQmxStartTask": (TaskHandle,),
    "DAQmxStopTask": (TaskHandle,),
    "DAQmxClearTask": (TaskHandle,),
    "DAQmxGetExtendedErrorInfo": (ctypes.c_char_p, uInt32),
    "DAQmxWaitForNextSampleClock": (TaskHandle, float64, ctypes.POINTER(bool32)),
    "DAQmxReadAnalogScalarF64": (TaskHandle, float64, ctypes.POINTER(float64),
                                 ctypes.POINTER(bool32)),
    "DAQmxWriteAnalogScalarF64": (TaskHandle, bool32, float64, float64, ctypes.POINTER(bool32)),
    "DAQmxCreateWatchdogTimerTaskEx": (_str, _str, ctypes.POINTER(TaskHandle), float64),
    "DAQmxCfgWatchdogAOExpirStates": (TaskHandle, _str, ctypes.POINTER(float64),
                                      ctypes.POINTER(int32), uInt32),
    "DAQmxControlWatchdogTask": (TaskHandle, int32),
}
# the calls of the compiled loop, by the number it records on an error
CALLS = {1: "DAQmxWaitForNextSampleClock", 2: "DAQmxReadAnalogScalarF64",
         3: "DAQmxWriteAnalogScalarF64", 4: "DAQmxControlWatchdogTask"}


class DaqmxError(BackendFault):
    """A DAQmx call returned an error: ``call``, ``code`` and the driver's text."""

    def __init__(self, call: str, code: int, text: str) -> None:
        super().__init__(f"{call} failed with DAQmx error {code}: {text.strip() or 'no text'}",
                         code=code)
        self.call = call
        self.text = text


def library_path() -> str:
    return os.environ.get(LIBRARY_ENV) or DEFAULT_LIBRARY


class Daqmx:
    """NI-DAQmx's C library (``path``: the default, :func:`library_path`), loaded for
    ctypes and for compiled code (the compiled loop's symbols resolve to the first
    library a process loads this way: one DAQmx library a process)."""

    def __init__(self, path: str | None = None) -> None:
        self.path = path or library_path()
        try:
            self.lib = ctypes.CDLL(self.path)
        except OSError as error:
            raise BackendUnavailable(
                f"NI-DAQmx C library {self.path!r} cannot be loaded ({error}); install NI's "
                f"driver or set {LIBRARY_ENV} to the library's path") from error
        for name, argtypes in PROTOTYPES.items():
            try:
                function = getattr(self.lib, name)
            except AttributeError as error:
                raise BackendUnavailable(f"{self.path!r} has no {name}: not NI-DAQmx's C "
                                         "library, or too old a version") from error
            function.argtypes, function.restype = argtypes, int32
        from llvmlite import binding  # the symbols of the compiled loop, by name
        binding.load_library_permanently(self.path)

    def error_text(self) -> str:
        size = self.lib.DAQmxGetExtendedErrorInfo(None, 0)
        buffer = ctypes.create_string_buffer(max(int(size), 1) + 1)
        self.lib.DAQmxGetExtendedErrorInfo(buffer, len(buffer))
        return buffer.value.decode("utf-8", "replace")

    def call(self, name: str, *args) -> int:
        """``name(*args)``; a negative status raises :class:`DaqmxError`, a warning
        (positive) is returned."""
        status = int(getattr(self.lib, name)(*args))
        if status < 0:
            raise DaqmxError(name, status, self.error_text())
        return status

    def create_task(self, name: str = "") -> int:
        handle = TaskHandle()
        self.call("DAQmxCreateTask", name.encode(), ctypes.byref(handle))
        return int(handle.value or 0)

    def clear_task(self, handle: int) -> None:
        self.call("DAQmxClearTask", handle)


@dataclass
class HwTimedChain:
    """One AI and one AO voltage channel, hardware-timed single point at ``rate_hz`` on
    the AI task's sample clock; ``watchdog`` (device name, timeout s) makes NI's
    hardware watchdog task with the AO expiration state ``safe_voltage``, started by
    :meth:`arm_watchdog`. Position µm =
    ``sensor_offset_um + sensor_um_per_v`` × AI volts. Handles are ints (0: none)."""

    daqmx: Daqmx
    ai_task: int
    ao_task: int
    watchdog_task: int
    timeout_s: float
    sensor_um_per_v: float
    sensor_offset_um: float
    safe_voltage: float
    _armed: bool = False

    @classmethod
    def open(cls, daqmx: Daqmx, *, ai_channel: str, ao_channel: str, rate_hz: float,
             ai_range_v=(-10.0, 10.0), ao_range_v=(-10.0, 10.0),
             ai_terminal: int = VAL_CFG_DEFAULT, sensor_um_per_v: float = 10.0,
             sensor_offset_um: float = 0.0, safe_voltage: float = 0.0, timeout_s: float = 0.1,
             ao_clock_source: str = "", watchdog: tuple[str, float] | None = None
             ) -> "HwTimedChain":
        chain = cls(daqmx, 0, 0, 0, timeout_s, sensor_um_per_v, sensor_offset_um, safe_voltage)
        device = ai_channel.split("/")[0]
        try:
            if watchdog is not None:  # before the others: it reserves the device's lines
                handle = TaskHandle()
                daqmx.call("DAQmxCreateWatchdogTimerTaskEx", watchdog[0].encode(), b"",
                           ctypes.byref(handle), float(watchdog[1]))
                chain.watchdog_task = int(handle.value or 0)
                daqmx.call("DAQmxCfgWatchdogAOExpirStates", chain.watchdog_task,
                           ao_channel.encode(), (float64 * 1)(safe_voltage),
                           (int32 * 1)(VAL_VOLTAGE), 1)
            chain.ai_task = daqmx.create_task("")
            daqmx.call("DAQmxCreateAIVoltageChan", chain.ai_task, ai_channel.encode(), b"",
                       int(ai_terminal), float(ai_range_v[0]), float(ai_range_v[1]), VAL_VOLTS,
                       None)
            daqmx.call("DAQmxCfgSampClkTiming", chain.ai_task, b"", float(rate_hz), VAL_RISING,
                       VAL_HW_TIMED_SINGLE_POINT, 1)
            chain.ao_task = daqmx.create_task("")
            daqmx.call("DAQmxCreateAOVoltageChan", chain.ao_task, ao_channel.encode(), b"",
                       float(ao_range_v[0]), float(ao_range_v[1]), VAL_VOLTS, None)
            source = ao_clock_source or f"/{device}/ai/SampleClock"
            daqmx.call("DAQmxCfgSampClkTiming", chain.ao_task, source.encode(), float(rate_hz),
                       VAL_RISING, VAL_HW_TIMED_SINGLE_POINT, 1)
            daqmx.call("DAQmxWriteAnalogScalarF64", chain.ao_task, 0, timeout_s,
                       float(safe_voltage), None)
            daqmx.call("DAQmxStartTask", chain.ao_task)  # waits for the AI task's clock
            daqmx.call("DAQmxStartTask", chain.ai_task)
        except BaseException:
            chain.close(write_safe=False)
            raise
        return chain

    def arm_watchdog(self) -> None:
        """Start the watchdog's timer (once): from now on the loop must reset it within
        its timeout, or the device puts the AO at the safe voltage. The fast loop calls
        it right before its first sample."""
        if self.watchdog_task and not self._armed:
            self.daqmx.call("DAQmxStartTask", self.watchdog_task)
            self._armed = True

    def handles(self):
        """(ai, ao, watchdog) for the compiled loop."""
        return self.ai_task, self.ao_task, self.watchdog_task

    def close(self, *, write_safe: bool = True) -> list[DaqmxError]:
        """The safe voltage (if asked), then every task stopped and cleared (the
        watchdog last, so it covers the output to the end); the errors met, in order."""
        errors = []
        steps = []
        if write_safe and self.ao_task:
            steps.append(("DAQmxWriteAnalogScalarF64",
                          (self.ao_task, 0, self.timeout_s, float(self.safe_voltage), None)))
        for handle in (self.ai_task, self.ao_task, self.watchdog_task):
            if handle:
                steps += [("DAQmxStopTask", (handle,)), ("DAQmxClearTask", (handle,))]
        for name, args in steps:
            try:
                self.daqmx.call(name, *args)
            except DaqmxError as error:
                errors.append(error)
        self.ai_task = self.ao_task = self.watchdog_task = 0
        self._armed = False
        return errors


# -- the calls from compiled code --------------------------------------------------------
key_numba_cache()  # before numba's import (pea_stage.core.jit)
try:
    from llvmlite import ir
    from numba.core import cgutils, types
    from numba.extending import intrinsic
except ImportError:  # pragma: no cover - exercised only where numba is missing
    intrinsic = None


def _c_call(name: str, spec: str):
    """An intrinsic calling the C function ``name`` -> int32; ``spec``, one letter an
    argument of the C call: ``h`` a handle (int64 → void*), ``i`` an int32, ``f`` a
    float64, ``p`` a numpy array (its data pointer), ``0`` a NULL pointer (no
    argument on the Python side)."""
    i8p, i32, f64 = ir.IntType(8).as_pointer(), ir.IntType(32), ir.DoubleType()
    kinds = {"h": i8p, "i": i32, "f": f64, "p": i8p, "0": i8p}
    function_type = ir.FunctionType(i32, [kinds[letter] for letter in spec])

    def codegen(context, builder, signature, values):
        function = cgutils.get_or_insert_function(builder.module, function_type, name)
        c_args, given_args = [], iter(zip(values, signature.args))
        for letter in spec:
            if letter == "0":
                c_args.append(ir.Constant(i8p, None))
                continue
            value, numba_type = next(given_args)
            if letter == "h":
                c_args.append(builder.inttoptr(context.cast(builder, value, numba_type,
                                                            types.int64), i8p))
            elif letter == "i":
                c_args.append(context.cast(builder, value, numba_type, types.int32))
            elif letter == "f":
                c_args.append(context.cast(builder, value, numba_type, types.float64))
            else:
                data = context.make_array(numba_type)(context, builder, value).data
                c_args.append(builder.bitcast(data, i8p))
        return builder.call(function, c_args)

    # numba's intrinsics take named arguments only: one typer an arity
    arity = len(spec.replace("0", ""))
    if arity == 2:
        def call(typingctx, a, b):  # noqa: ARG001
            return types.int32(a, b), codegen
    elif arity == 3:
        def call(typingctx, a, b, c):  # noqa: ARG001
            return types.int32(a, b, c), codegen
    else:
        def call(typingctx, a, b, c, d):  # noqa: ARG001
            return types.int32(a, b, c, d), codegen
    return intrinsic(call)


if intrinsic is not None:
    # (handle, timeout s, isLate: uint32[1])
    wait_for_next_sample_clock = _c_call("DAQmxWaitForNextSampleClock", "hfp")
    # (handle, timeout s, value: float64[1]); reserved NULL
    read_analog_scalar = _c_call("DAQmxReadAnalogScalarF64", "hfp0")
    # (handle, autoStart, timeout s, value); reserved NULL
    write_analog_scalar = _c_call("DAQmxWriteAnalogScalarF64", "hiff0")
    # (handle, action)
    control_watchdog = _c_call("DAQmxControlWatchdogTask", "hi")
    # (buffer: uint8[n], n)
    extended_error_info = _c_call("DAQmxGetExtendedErrorInfo", "pi")

__all__ = ["CALLS", "Daqmx", "DaqmxError", "HwTimedChain", "LIBRARY_ENV", "library_path"]
