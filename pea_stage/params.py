"""Every node parameter, declared once: name, type, default, unit, range, description.

Pure Python (no rclpy): the nodes declare their parameters from this table
(:mod:`pea_stage.nodes.common`), validate proposed values with :func:`check`, and
``docs/ros_interface.md`` lists it (:func:`markdown_table`).

Types: ``double`` accepts integers too (a YAML ``1`` for a double is common and is
coerced to 1.0); ``integer``; ``bool``; ``string`` (``choices`` if given);
``double_array``. Positions in parameters are in µm (names end in ``_um``) because the
published gains are defined in µm; everything on topics is SI (m, m/s, V).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from .core.errors import ParameterError
from .core.gains import THESIS
from .core.laws import COMPILED_LAWS, LAW_NAMES
from .core.robust_ntsmc import DISCRETISATIONS, ROBUST_10KHZ

DOUBLE = "double"
INTEGER = "integer"
BOOL = "bool"
STRING = "string"
DOUBLE_ARRAY = "double_array"
STRING_ARRAY = "string_array"


@dataclass(frozen=True)
class ParamSpec:
    name: str
    type: str
    default: object
    unit: str
    description: str
    minimum: float | None = None  # inclusive
    maximum: float | None = None  # inclusive
    choices: tuple[str, ...] = ()
    read_only: bool = False  # fixed after start-up (changing it live is refused)
    exclusive_minimum: bool = False

    def allowed(self) -> str:
        if self.choices:
            return "one of " + ", ".join(self.choices)
        kind = {DOUBLE: "a finite number", INTEGER: "an integer", BOOL: "true or false",
                STRING: "a string", DOUBLE_ARRAY: "a non-empty list of finite numbers",
                STRING_ARRAY: "a list of strings"}[self.type]
        bounds = []
        if self.minimum is not None:
            bounds.append(f"{'>' if self.exclusive_minimum else '>='} {self.minimum:g}")
        if self.maximum is not None:
            bounds.append(f"<= {self.maximum:g}")
        return kind + (" " + " and ".join(bounds) if bounds else "")


def check(spec: ParamSpec, value: object) -> object:
    """Return ``value`` coerced to the spec's type, or raise :class:`ParameterError`."""
    bad = ParameterError(spec.name, value, spec.allowed())
    if spec.type == BOOL:
        if not isinstance(value, bool):
            raise bad
        return value
    if spec.type == STRING:
        if not isinstance(value, str) or (spec.choices and value not in spec.choices):
            raise bad
        return value
    if spec.type == STRING_ARRAY:
        if value is None:  # what `name:=[]` gives: an empty array of no type
            return ()
        if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
            raise bad
        items = list(value)
        if not all(isinstance(item, str) for item in items):
            raise bad
        return tuple(items)
    if spec.type == DOUBLE_ARRAY:
        if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
            raise bad
        items = list(value)
        if not items:
            raise bad
        return tuple(_bounded(spec, item, bad) for item in items)
    if spec.type == INTEGER:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad
        return int(_bounded(spec, value, bad))
    return _bounded(spec, value, bad)


def _bounded(spec: ParamSpec, value: object, bad: ParameterError) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise bad
    number = float(value)
    if not math.isfinite(number):
        raise bad
    if spec.minimum is not None:
        if number < spec.minimum or (spec.exclusive_minimum and number == spec.minimum):
            raise bad
    if spec.maximum is not None and number > spec.maximum:
        raise bad
    return number


def _d(name, default, unit, description, lo=None, hi=None, *, gt=False, ro=False):
    return ParamSpec(name, DOUBLE, float(default), unit, description, lo, hi,
                     read_only=ro, exclusive_minimum=gt)


TIMING = ParamSpec(
    "timing", STRING, "lockstep", "-",
    "lockstep: simulated time; the plant advances one period per command and publishes "
    "/clock, the controller computes each sample when its measurement and reference "
    "point are there (neither needs use_sim_time); realtime: wall clock "
    "(use_sim_time:=true is refused)",
    choices=("lockstep", "realtime"), read_only=True)
JOINT = ParamSpec("joint_name", STRING, "stage_x", "-",
                  "joint name carried in every JointState / JointTrajectory", read_only=True)
U_MIN = _d("u_min", -5.0, "V", "lowest voltage command (amplifier input limit)", -1000, 1000)
U_MAX = _d("u_max", 20.0, "V", "highest voltage command (the published 100 µm step needs "
           "≈ 18.3 V static)", -1000, 1000)
MODEL = (
    _d("model.a1", 183.7, "1/s", "damping coefficient of the stage model", 0, gt=True),
    _d("model.a0", 1.076e7, "1/s²", "stiffness coefficient of the stage model", 0, gt=True),
    _d("model.b0", 5.876e7, "µm/(V·s²)", "input gain of the stage model", 0, gt=True),
)

def _i(name, default, unit, description, lo=None, hi=None, *, ro=True):
    return ParamSpec(name, INTEGER, int(default), unit, description, lo, hi, read_only=ro)


def _s(name, default, description, choices=(), *, unit="-", ro=True):
    return ParamSpec(name, STRING, default, unit, description, choices=choices, read_only=ro)


# The plant's backend, its options (each backend's own constructor options) and the
# safety layer between every command and the backend (pea_stage/backends/safety.py).
PLANT_BACKEND: tuple[ParamSpec, ...] = (
    _s("backend", "sim", "stage backend: sim (the simulated stage), pi_gcs (a PI "
       "controller over GCS 2), nidaqmx (an NI-DAQmx analog chain) or any entry point "
       "of the group pea_stage.backends; an unknown name stops the node (exit 2) with "
       "the list of available ones. Hardware backends need timing realtime"),
    _s("stage", "nominal", "backend sim: nominal (the published model, exact state: "
       "position and velocity), or a stage preset of config/stages (e.g. realistic: "
       "position only), or a stage YAML path"),
    _d("safe_voltage", 0.0, "V", "the voltage every safe state ramps to (watchdog, "
       "e-stop, fault, deactivation, exit); must lie within the effective limits "
       "(u_min..u_max ∩ the backend's)", -1000, 1000, ro=True),
    _d("safety.slew_rate", 1.0e6, "V/s", "largest rate of change of the voltage the "
       "backend gets (the default lets the published 10 kHz runs through unchanged: "
       "≤ 25 V per 0.1 ms; set your amplifier's for hardware)", 0.0, 1e9, gt=True, ro=True),
    _i("safety.watchdog_periods", 500, "periods", "no fresh command for this many "
       "periods (default: 0.5 s at 1 kHz, longer than the stalls a loaded machine "
       "gives) → state safe, ramp to safe_voltage; the next command resumes from the "
       "present output (lockstep: simulated time, which only advances with commands; "
       "realtime: the plant's loop time, its own stalls counted as 10 periods at most)",
       1, 10_000_000),
    _d("safety.position_min_um", -1e6, "µm", "lowest plausible measured position "
       "(intersected with the backend's sensor range); outside → fault", -1e9, 1e9, ro=True),
    _d("safety.position_max_um", 1e6, "µm", "highest plausible measured position "
       "(intersected with the backend's sensor range); outside → fault", -1e9, 1e9, ro=True),
    _d("safety.max_speed_um_s", 0.0, "µm/s", "a measurement farther than max_speed·Δt + "
       "jump_tolerance from the last good one → fault (0: no check)", 0.0, 1e12, ro=True),
    _d("safety.jump_tolerance_um", 0.0, "µm", "see safety.max_speed_um_s (noise margin)",
       0.0, 1e6, ro=True),
    _i("safety.measurement_timeout_periods", 0, "periods", "realtime: no measurement "
       "for this many periods → fault (0: off)", 0, 10_000_000),
    _i("safety.stuck_periods", 0, "periods", "this many identical positions in a row → "
       "fault \"sensor stuck\" (0: off; only for a noisy sensor; ≥ 2)", 0, 10_000_000),
    _i("safety.resume_periods", 10, "periods", "with safety.auto_resume: consecutive "
       "good measurements that clear a fault", 1, 10_000_000),
    ParamSpec("safety.auto_resume", BOOL, True, "-", "a fault clears by itself after "
              "safety.resume_periods good measurements (false: it needs ~/reset)",
              read_only=True),
    _d("recovery_backoff_s", 0.1, "s (wall)", "after a backend fault: the first "
       "on_error retry waits this long, then twice as long each time", 0.0, 60.0, ro=True),
    _d("recovery_backoff_max_s", 5.0, "s (wall)", "the longest wait between two on_error "
       "retries", 0.0, 600.0, ro=True),
    _d("diagnostics_period", 1.0, "s (wall)", "period of the plant's /diagnostics "
       "(also sent at every safety state change)", 0.01, 60.0, ro=True),
    # pi_gcs (pea_stage/backends/pi_gcs.py PiGcsOptions)
    _s("pi_gcs.host", "127.0.0.1", "pi_gcs: controller's TCP host"),
    _i("pi_gcs.port", 50000, "-", "pi_gcs: controller's TCP port", 1, 65535),
    _s("pi_gcs.serial_port", "", "pi_gcs: RS-232 device instead of TCP (empty: TCP)"),
    _i("pi_gcs.baudrate", 115200, "Bd", "pi_gcs: RS-232 baud rate", 300, 4_000_000),
    _s("pi_gcs.axis", "1", "pi_gcs: GCS axis for SVO/SVA/POS?"),
    _i("pi_gcs.channel", 1, "-", "pi_gcs: sensor and piezo channel for TSP?/VOL?/VMA?/VMI?",
       1, 1000),
    _s("pi_gcs.sensor_query", "TSP?", "pi_gcs: position query", ("TSP?", "POS?")),
    _d("pi_gcs.timeout_s", 0.25, "s", "pi_gcs: time-out of every query", 0.0, 60.0, gt=True,
       ro=True),
    _d("pi_gcs.connect_timeout_s", 1.0, "s", "pi_gcs: time-out of a connection attempt",
       0.0, 60.0, gt=True, ro=True),
    _i("pi_gcs.reconnect_tries", 4, "-", "pi_gcs: reconnection attempts per on_error "
       "(the first at once)", 0, 100),
    _d("pi_gcs.reconnect_backoff_s", 0.05, "s", "pi_gcs: wait before the second attempt, "
       "doubling", 0.0, 60.0, ro=True),
    _d("pi_gcs.reconnect_backoff_max_s", 1.0, "s", "pi_gcs: longest wait between attempts",
       0.0, 600.0, ro=True),
    _d("pi_gcs.stall_timeout_s", 0.05, "s", "pi_gcs: a position unchanged this long (and "
       "pi_gcs.stall_reads reads) is a stalled sensor (0: off)", 0.0, 60.0, ro=True),
    _i("pi_gcs.stall_reads", 100, "-", "pi_gcs: see pi_gcs.stall_timeout_s", 2, 100_000),
    _d("pi_gcs.max_rate_hz", 1000.0, "Hz", "pi_gcs: the loop rate the link holds, reported "
       "as the backend's limit (rate_hz above it is refused)", 0.0, 100000.0, gt=True,
       ro=True),
    _i("pi_gcs.error_check_periods", 1, "periods", "pi_gcs: ERR? rides with every N-th "
       "position query (in the same write); a device error is reported within N periods",
       1, 10_000),
    # nidaqmx (pea_stage/backends/nidaqmx_backend.py DaqOptions; its rate is rate_hz)
    _s("nidaqmx.ao_channel", "Dev1/ao0", "nidaqmx: AO channel to the amplifier input"),
    _s("nidaqmx.ai_channel", "Dev1/ai0", "nidaqmx: AI channel from the sensor module"),
    ParamSpec("nidaqmx.ao_range_v", DOUBLE_ARRAY, (-10.0, 10.0), "V", "nidaqmx: AO range "
              "[low, high]", -10.5, 10.5, read_only=True),
    ParamSpec("nidaqmx.ai_range_v", DOUBLE_ARRAY, (-10.0, 10.0), "V", "nidaqmx: AI range "
              "[low, high]", -10.5, 10.5, read_only=True),
    _s("nidaqmx.ai_terminal", "default", "nidaqmx: AI terminal configuration",
       ("default", "rse", "nrse", "diff", "pseudo_diff")),
    _d("nidaqmx.amplifier_gain", 10.0, "V/V", "nidaqmx: piezo volts per amplifier-input "
       "volt", 0.0, 1000.0, gt=True, ro=True),
    ParamSpec("nidaqmx.piezo_limits_v", DOUBLE_ARRAY, (-20.0, 120.0), "V", "nidaqmx: "
              "[low, high] at the piezo (divided by the gain, intersected with the AO "
              "range)", -10000, 10000, read_only=True),
    _d("nidaqmx.sensor_um_per_v", 10.0, "µm/V", "nidaqmx: position per sensor-module volt",
       -10000, 10000, ro=True),
    _d("nidaqmx.sensor_offset_um", 0.0, "µm", "nidaqmx: position at 0 V from the sensor",
       -10000, 10000, ro=True),
    ParamSpec("nidaqmx.sensor_output_v", DOUBLE_ARRAY, (-10.5, 10.5), "V", "nidaqmx: the "
              "sensor module's output span [low, high] (intersected with the AI range)",
              -10.5, 10.5, read_only=True),
    _d("nidaqmx.timeout_s", 0.1, "s", "nidaqmx: per read / write", 0.001, 10.0, ro=True),
    _s("nidaqmx.ao_clock_source", "", "nidaqmx: AO sample clock terminal (empty: the AI "
       "task's)"),
)

# Real-time options of a node's loop (pea_stage/nodes/rt_options.py), applied in the
# thread that spins it at start; a refused option is a warning, never fatal. Shared:
# a node splices *RT_OPTIONS into its tuple and defines start_realtime() (common.run_node
# calls it), as the plant does.
RT_OPTIONS: tuple[ParamSpec, ...] = (
    _i("rt.sched_fifo_priority", 0, "-", "SCHED_FIFO priority of the loop's thread "
       "(1..99; 0: off; needs CAP_SYS_NICE or an rtprio limit, else refused with a "
       "warning)", 0, 99),
    _s("rt.cpu_affinity", "", "CPUs for the loop's thread, a string such as '1' or "
       "'0,2-3' (quoted on the command line: rt.cpu_affinity:=\"'1'\"; empty: off; a "
       "CPU not available is refused with a warning)"),
    ParamSpec("rt.lock_memory", BOOL, False, "-", "mlockall(MCL_CURRENT | MCL_FUTURE) at "
              "start (needs CAP_IPC_LOCK or a memlock limit, else refused with a warning)",
              read_only=True),
    _s("rt.gc", "default", "garbage collector in the loop: default, freeze (collect once, "
       "then scan only what the loop allocates) or disable (bounded runs only)",
       ("default", "freeze", "disable")),
)

PLANT: tuple[ParamSpec, ...] = (
    TIMING,
    _d("rate_hz", 10000.0, "Hz", "lockstep: samples per simulated second (one period per "
       "command; must equal the controller's rate_hz); realtime: integration and "
       "publication rate", 1.0, 100000.0, ro=True),
    _d("clock_start", 1.0, "s", "lockstep: simulated time of the first sample (the "
       "experiment epoch; keep equal to the trajectory's start_time)", 0.0, 1e6, gt=True,
       ro=True),
    _d("clock_period", 0.01, "s", "lockstep: publish /clock every this much simulated "
       "time (whole samples; 0: every sample), with every re-send, and within 50 ms (wall) "
       "when the loop pauses between two; the controller does not use /clock, the "
       "trajectory and the replay pace on it", 0.0, 10.0, ro=True),
    *(replace(spec, read_only=True) for spec in MODEL),
    _d("disturbance.cos_gain", 0.2, "µm/s²", "p = cos_gain·cos(x) + sin_gain·sin(x')",
       -1e9, 1e9, ro=True),
    _d("disturbance.sin_gain", 0.1, "µm/s²", "see disturbance.cos_gain", -1e9, 1e9, ro=True),
    ParamSpec("substeps", INTEGER, 2, "-", "disturbance sub-steps per period "
              "(the linear part is exact)", 1, 1000, read_only=True),
    _d("initial_position_um", 0.0, "µm", "stage position at start", -1e4, 1e4, ro=True),
    _d("initial_velocity_um_s", 0.0, "µm/s", "stage velocity at start", -1e7, 1e7, ro=True),
    U_MIN, U_MAX, JOINT,
    ParamSpec("start_subscribers", INTEGER, 0, "-", "lockstep: publish the first sample "
              "only once measured_state has this many subscribers (and 0.5 s more), so "
              "that a recorder started with the nodes misses nothing", 0, 100,
              read_only=True),
    _d("resend_period", 0.2, "s (wall)", "lockstep: re-publish /clock and the state when "
       "no command arrived for this long, then at doubling intervals up to 2 s (late "
       "joiners, lost messages; a finished run goes quiet)", 0.001, 60.0),
    *PLANT_BACKEND,
    *RT_OPTIONS,
)

_R = ROBUST_10KHZ
ROBUST: tuple[ParamSpec, ...] = (
    _d("robust.control_bandwidth_hz", _R.control_bandwidth_hz, "Hz", "robust_ntsmc: "
       "ω_c/2π of the linearised error dynamics e'' + 2ζω_c e' + ω_c² e = 0", 0.0, 1e5,
       gt=True),
    _d("robust.damping", _R.damping, "-", "robust_ntsmc: ζ of those error dynamics", 0.0,
       100.0, gt=True),
    _d("robust.exponent_n", _R.exponent_n, "-", "robust_ntsmc: N = α1, α2 = N/(2 − N); "
       "0 < N <= 1 (N < 1: finite time)", 0.0, 1.0, gt=True),
    _d("robust.error_scale_um", _R.error_scale_um, "µm", "robust_ntsmc: the error at "
       "which the power-law gains equal the linear ones (ω_c², 2ζω_c)", 0.0, 1e4, gt=True),
    _d("robust.observer_bandwidth_hz", _R.observer_bandwidth_hz, "Hz", "robust_ntsmc: "
       "ω_o/2π of the extended state observer, all poles at exp(−ω_o T) (quasi_static: "
       "the static disturbance observer, <= 29 Hz)", 0.0, 1e5, gt=True),
    ParamSpec("robust.extended_states", INTEGER, _R.extended_states, "-", "robust_ntsmc: "
              "extended states of the observer: 1 (f) or 2 (f and f')", 1, 2),
    _d("robust.k1", _R.k1, "-", "robust_ntsmc: reaching gain of sig^β1(s) (0 with k2 = "
       "eta2 = 0: reaching law off)", 0.0, 1e9),
    _d("robust.k2", _R.k2, "-", "robust_ntsmc: reaching gain of sig^β2(s)", 0.0, 1e9),
    _d("robust.rho3", _R.rho3, "-", "robust_ntsmc: β1 = 1 − 1/ρ3, β2 = 1 + 1/ρ3, ρ3 > 1",
       1.0, 1e6, gt=True),
    _d("robust.eta2", _R.eta2, "µm/s³", "robust_ntsmc: switching gain of the reaching "
       "law (implicit: no chattering)", 0.0, 1e9),
    _d("robust.b0_scale", _R.b0_scale, "-", "robust_ntsmc: the input gain the law "
       "assumes, as a factor of model.b0", 0.0, 100.0, gt=True),
    ParamSpec("robust.discretisation", STRING, _R.discretisation, "-", "robust_ntsmc: "
              "dynamic (the fast loop, ≈ 10 kHz) or quasi_static (a rate below twice the "
              "522 Hz resonance, e.g. 1 kHz)", choices=DISCRETISATIONS),
)
# The tuned baselines at 10 kHz (config/baselines/*_10000hz.yaml, written by
# scripts/tune_baselines.py; test_params checks these defaults against them).
BASELINES: tuple[ParamSpec, ...] = (
    _d("pid_ff.kp", 0.00138042, "V/µm", "pid_ff: proportional gain", 0.0, 1e3),
    _d("pid_ff.ki", 52.0871, "V/(µm·s)", "pid_ff: integral gain", 0.0, 1e6),
    _d("pid_ff.kd", 6.34323e-05, "V·s/µm", "pid_ff: derivative gain, on the filtered "
       "difference of the measured position", 0.0, 1e3),
    _d("pid_ff.derivative_cutoff_hz", 3070.93, "Hz", "pid_ff: cut-off of that filter "
       "(below Nyquist)", 0.0, 1e5, gt=True),
    _d("irc_pi.irc_gain", 355.242, "V/(µm·s)", "irc_pi: gain k of the IRC integrator",
       0.0, 1e7, gt=True),
    _d("irc_pi.feedthrough", 6.92726, "µm/V", "irc_pi: feedthrough D' (> the static "
       "gain b0/a0)", 0.0, 1e4, gt=True),
    _d("irc_pi.kp", 1.40891, "-", "irc_pi: proportional gain of the outer PI", 0.0, 1e3),
    _d("irc_pi.ki", 568.438, "1/s", "irc_pi: integral gain of the outer PI", 0.0, 1e7),
    _d("sign_smc.lam", 6260.29, "1/s", "sign_smc: λ of s = e' + λe", 0.0, 1e7, gt=True),
    _d("sign_smc.k_switch", 0.656046, "V", "sign_smc: switching gain K of −K·sgn(s)",
       0.0, 1e3, gt=True),
    _d("sign_smc.observer_bandwidth_hz", 248.688, "Hz", "sign_smc: ω_o/2π of its "
       "velocity observer", 0.0, 1e5, gt=True),
)

CONTROLLER: tuple[ParamSpec, ...] = (
    ParamSpec("law", STRING, "ntsmc", "-",
              "ntsmc: sampled NTSMC, exact-ZOH design for ≈ 10 kHz; ntsmc_1khz: "
              "quasi-static NTSMC design stable at 1 kHz; pid: PID baseline (these three "
              "need a measured velocity; pid only with pid.kd > 0); from the measured "
              "position alone: robust_ntsmc (robust NTSMC with an extended state "
              "observer), pid_ff (PID + feedforward + anti-windup), irc_pi (integral "
              "resonant control + outer PI), sign_smc (first-order sign SMC)",
              choices=LAW_NAMES),
    TIMING,
    *RT_OPTIONS,
    _d("rate_hz", 10000.0, "Hz", "control rate: the law's period 1/rate_hz (realtime: a "
       "wall-clock timer; lockstep: must equal the plant's rate_hz, the measurement stamps "
       "are one period apart)", 1.0, 100000.0, ro=True),
    U_MIN, U_MAX,
    _d("slew_rate", 0.0, "V/s", "the drive's slew-rate limit, for the laws that limit "
       "their own output rate to it (robust_ntsmc, sign_smc); 0: none", 0.0, 1e9),
    *(_d(f"ntsmc.{name}", value, unit, text, lo)
      for name, value, unit, text, lo in (
          ("c1", THESIS.c1, "1/s²·µm^(1-α1)", "error gain, > 0", 0.0),
          ("c2", THESIS.c2, "1/s·(µm/s)^(1-α2)", "error-rate gain, > 0", 0.0),
          ("alpha1", THESIS.alpha1, "-", "N, 0 < N < 2 (finite time needs N < 1)", 0.0),
          ("alpha2", THESIS.alpha2, "-", "N/(2-N)", 0.0),
          ("k1", THESIS.k1, "-", "reaching gain, > 0", 0.0),
          ("k2", THESIS.k2, "-", "reaching gain, > 0", 0.0),
          ("beta1", THESIS.beta1, "-", "1 - 1/rho3, rho3 > 1", 0.0),
          ("beta2", THESIS.beta2, "-", "1 + 1/rho3", 0.0),
          ("eta2", THESIS.eta2, "µm/s³", "switching gain >= sup|p'|", 0.0),
      )),
    _d("quasi_static.ki", 20.0, "1/s", "ntsmc_1khz: integral gain of the slow correction "
       "on the measured deviation", 0.0, 40.0),
    _d("quasi_static.kp", 0.0, "-", "ntsmc_1khz: proportional gain of that correction "
       "(< 2ζ)", 0.0, 0.05),
    _d("pid.kp", 0.0, "V/µm", "pid: proportional gain", 0.0, 1e3),
    _d("pid.ki", 10.0, "V/(µm·s)", "pid: integral gain", 0.0, 1e5),
    _d("pid.kd", 0.0, "V·s/µm", "pid: derivative gain (on x' − xd')", 0.0, 1e3),
    ParamSpec("pid.feedforward", BOOL, False, "-", "pid: add the static feedforward "
              "xd/(b0/a0)"),
    *ROBUST,
    *BASELINES,
    *MODEL,
    ParamSpec("measurement_timeout_periods", INTEGER, 10, "periods", "realtime: a "
              "measurement older than this many control periods is missing → safe output",
              1, 100000),
    ParamSpec("safe_output", STRING, "hold", "-", "while the measurement is missing or "
              "malformed: hold = keep the last command computed from good data (no jump; "
              "safe_voltage before the first one), fixed = send safe_voltage",
              choices=("hold", "fixed")),
    _d("safe_voltage", 0.0, "V", "the fixed safe output (clamped to [u_min, u_max])",
       -1000, 1000),
    _d("diagnostics_period", 1.0, "s (wall)", "period of /diagnostics messages", 0.01, 60.0,
       ro=True),
    JOINT,
    ParamSpec("start_subscribers", INTEGER, 0, "-", "lockstep: compute the first sample "
              "only once command has this many matched subscribers (and controller_state "
              "one less), so that a recorder misses nothing", 0, 100, read_only=True),
    ParamSpec("publish_controller_state", BOOL, True, "-", "publish controller_state: "
              "the reference used for each sample (position m, velocity m/s) and the "
              "sliding variable (effort, m/s²), for recording", read_only=True),
    ParamSpec("sample_log", STRING, "", "path", "if set, write every computed sample "
              "(t, x, v, u, xd, xd', s in s, µm, µm/s, V, µm/s², and the wall time) as CSV there at the end of "
              "the experiment and at exit", read_only=True),
)

TRAJECTORY: tuple[ParamSpec, ...] = (
    replace(TIMING, description="lockstep: follow the plant's /clock (use_sim_time is "
            "switched on unless set; use_sim_time:=false is refused); realtime: wall clock "
            "(use_sim_time:=true is refused)"),
    ParamSpec("experiment", STRING, "step", "-", "reference to publish",
              choices=("step", "step_series", "complex", "sine", "triangle"), read_only=True),
    _d("sample_rate_hz", 10000.0, "Hz", "spacing of the published reference points (equal "
       "to the controller's rate_hz, so every sample has its point)", 1.0, 100000.0, ro=True),
    _d("start_time", 1.0, "s", "ROS time of the experiment's t = 0; if already past when "
       "the controller connects (real time), the experiment starts start_delay later",
       0.0, 1e12, ro=True),
    _d("start_delay", 0.5, "s", "real time: lead between connection and the start", 0.0,
       60.0, ro=True),
    ParamSpec("wait_for_measurement", BOOL, True, "-", "real time: the connection also "
              "needs the plant's first measured_state, so the start is start_delay after "
              "both the controller's subscription and a measurement were seen (false: "
              "after the controller's subscription alone)", read_only=True),
    _d("chunk_duration", 0.05, "s", "each JointTrajectory message covers this much time",
       0.001, 10.0, ro=True),
    _d("preview", 0.2, "s", "publish points at least this far ahead of the node's clock",
       0.0, 60.0, ro=True),
    _d("step.amplitude_um", 10.0, "µm", "step height", -1e4, 1e4, ro=True),
    _d("step.initial_um", 0.0, "µm", "level before the step", -1e4, 1e4, ro=True),
    _d("step.t_step", 0.0, "s", "instant of the step", 0.0, 1e6, ro=True),
    _d("step.duration", 12.0, "s", "experiment length", 0.0, 1e6, gt=True, ro=True),
    ParamSpec("step_series.levels_um", DOUBLE_ARRAY,
              (1.0, 2.0, 3.0, 5.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0,
               100.0), "µm", "levels, each held for step_series.dwell", -1e4, 1e4,
              read_only=True),
    _d("step_series.dwell", 12.0, "s", "time per level", 0.0, 1e6, gt=True, ro=True),
    _d("complex.duration", 16.0, "s", "length of the published complex signal", 0.0, 1e6,
       gt=True, ro=True),
    _d("sine.amplitude_um", 10.0, "µm", "sine amplitude", -1e4, 1e4, ro=True),
    _d("sine.frequency_hz", 1.0, "Hz", "sine frequency", 0.0, 1e4, ro=True),
    _d("sine.offset_um", 0.0, "µm", "sine offset", -1e4, 1e4, ro=True),
    _d("sine.duration", 10.0, "s", "experiment length", 0.0, 1e6, gt=True, ro=True),
    _d("triangle.low_um", 0.0, "µm", "triangle low level", -1e4, 1e4, ro=True),
    _d("triangle.high_um", 20.0, "µm", "triangle high level", -1e4, 1e4, ro=True),
    _d("triangle.frequency_hz", 1.0, "Hz", "triangle frequency", 0.0, 1e4, gt=True, ro=True),
    _d("triangle.duration", 10.0, "s", "experiment length", 0.0, 1e6, gt=True, ro=True),
    JOINT,
)

RECORDER: tuple[ParamSpec, ...] = (
    ParamSpec("output", STRING, "", "path", "bag directory to create (refused if it "
              "exists); empty: runs/bag_<date>_<time>", read_only=True),
    ParamSpec("topics", STRING_ARRAY,
              ("measured_state", "command", "controller_state", "reference",
               "experiment_done", "/diagnostics"), "-",
              "topics to record (relative names resolve in the recorder's namespace)",
              read_only=True),
    ParamSpec("nodes", STRING_ARRAY, ("plant", "controller", "trajectory"), "-",
              "nodes whose parameters are stored in the bag at the start", read_only=True),
    ParamSpec("description", STRING, "", "-", "free text stored with the run",
              read_only=True),
    ParamSpec("stop_on_done", BOOL, True, "-", "close the bag and exit 0 once "
              "experiment_done arrived and the other topics were quiet for linger", read_only=True),
    _d("linger", 0.5, "s (wall)", "after experiment_done, close once no other message "
       "arrived for this long", 0.0, 60.0, ro=True),
    _d("flush_period", 0.1, "s (wall)", "the bag is flushed to disk this often: at most "
       "this much is lost if the recorder is killed", 0.01, 10.0, ro=True),
)

REPLAY: tuple[ParamSpec, ...] = (
    ParamSpec("bag", STRING, "", "path", "bag directory (or .mcap file) to replay",
              read_only=True),
    ParamSpec("topics", STRING_ARRAY, (), "-", "topics to publish as recorded; empty: "
              "every topic but /clock", read_only=True),
    ParamSpec("remap", STRING_ARRAY, (), "-", "renames, each 'from:=to' (bag topic := "
              "published topic; 'from=to' on a command line)", read_only=True),
    ParamSpec("timing", STRING, "original", "-", "original: at the recorded receive times "
              "scaled by 1/rate; clock: when the live /clock reaches each message's header "
              "stamp minus lead (needs use_sim_time:=true)", choices=("original", "clock"),
              read_only=True),
    _d("rate", 1.0, "-", "original timing: playback speed factor", 0.0, 1000.0, gt=True,
       ro=True),
    _d("lead", 0.2, "s", "clock timing: publish this long before the header stamp",
       0.0, 60.0, ro=True),
    ParamSpec("publish_clock", BOOL, False, "-", "original timing: drive /clock with the "
              "bag's time", read_only=True),
    ParamSpec("wait_for_subscribers", INTEGER, 0, "-", "original timing: start only when "
              "every replayed topic has this many subscribers", 0, 100, read_only=True),
)

def _named(table: tuple[ParamSpec, ...], keep) -> tuple[ParamSpec, ...]:
    return tuple(spec for spec in table if keep(spec.name))


_EXPERIMENT_PREFIXES = ("step.", "step_series.", "complex.", "sine.", "triangle.")
_LIVE_LAW_PREFIXES = ("robust.", "pid_ff.", "irc_pi.", "sign_smc.")
# The in-process fast loop (nodes/stage.py): the controller's position-only laws and
# limits, the trajectory's experiments and the plant's initial state, declared there
# once and taken here by name; only the gains change live (at a sample boundary).
STAGE: tuple[ParamSpec, ...] = (
    ParamSpec("law", STRING, "robust_ntsmc", "-", "the position-only law the fast loop "
              "runs (compiled): robust_ntsmc (dynamic discretisation), pid_ff, irc_pi, "
              "sign_smc", choices=COMPILED_LAWS, read_only=True),
    *(replace(spec, read_only=not spec.name.startswith(_LIVE_LAW_PREFIXES)
              or spec.name == "robust.discretisation")
      for spec in _named(CONTROLLER, lambda n: n in (
          "rate_hz", "u_min", "u_max", "slew_rate", "safe_voltage", "diagnostics_period",
          "joint_name") or n.startswith(_LIVE_LAW_PREFIXES + ("model.", "rt.")))),
    *_named(TRAJECTORY, lambda n: n == "experiment" or n.startswith(_EXPERIMENT_PREFIXES)),
    *_named(PLANT, lambda n: n in ("initial_position_um", "initial_velocity_um_s")),
    _s("stage", "realistic", "the simulated stage: a preset of config/stages (name) or a "
       "stage YAML path"),
    _d("spin_us", 50.0, "µs", "the loop sleeps (absolute, CLOCK_MONOTONIC) to this long "
       "before each deadline, then spins to it", 0.0, 1e6, ro=True),
    _d("late_threshold_us", 10.0, "µs", "a sample woken later than this after its "
       "deadline counts as late", 0.0, 1e6, ro=True),
    ParamSpec("samples_per_message", INTEGER, 100, "-", "records per message on samples "
              "(std_msgs/Float64MultiArray; docs/ros_interface.md)", 1, 100000,
              read_only=True),
    ParamSpec("state_decimation", INTEGER, 10, "-", "measured_state carries every n-th "
              "sample (10 at 10 kHz: 1 kHz for live viewers; samples carries all)", 1,
              100000, read_only=True),
    ParamSpec("start_subscribers", INTEGER, 0, "-", "start the experiment only once "
              "samples has this many matched subscribers (and 0.5 s more), so that a "
              "recorder misses nothing", 0, 100, read_only=True),
)

NODES: dict[str, tuple[ParamSpec, ...]] = {
    "plant": PLANT, "controller": CONTROLLER, "trajectory": TRAJECTORY,
    "recorder": RECORDER, "replay": REPLAY, "stage": STAGE,
}


def specs(node: str) -> dict[str, ParamSpec]:
    return {spec.name: spec for spec in NODES[node]}


def defaults(node: str) -> dict[str, object]:
    return {spec.name: spec.default for spec in NODES[node]}


def check_all(node: str, values: dict) -> dict[str, object]:
    """Check every value of ``values`` against the node's table; unknown names fail."""
    table = specs(node)
    out = {}
    for name, value in values.items():
        if name not in table:
            raise ParameterError(name, value, f"a parameter of {node}: {sorted(table)}")
        out[name] = check(table[name], value)
    return out


def markdown_table(node: str) -> str:
    rows = ["| name | type | default | unit | allowed | live | description |",
            "|---|---|---|---|---|---|---|"]
    for spec in NODES[node]:
        default = spec.default
        if isinstance(default, tuple):
            default = "[" + ", ".join(f"{v:g}" if isinstance(v, float) else str(v)
                                      for v in default) + "]"
        elif isinstance(default, str):
            default = f'"{default}"'
        elif isinstance(default, float):
            default = f"{default:g}"
        rows.append(f"| `{spec.name}` | {spec.type} | {default} | {spec.unit} | "
                    f"{spec.allowed()} | {'no' if spec.read_only else 'yes'} | "
                    f"{spec.description} |")
    return "\n".join(rows)


if __name__ == "__main__":  # print the tables (used to write docs/ros_interface.md)
    for node_name in NODES:
        print(f"### {node_name}\n\n{markdown_table(node_name)}\n")
