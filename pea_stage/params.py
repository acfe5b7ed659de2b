"""Every node parameter, declared once: name, type, default, unit, range, description.

Pure Python (no rclpy): the nodes declare their parameters from this table
(:mod:`pea_stage.nodes.common`), validate proposed values with :func:`check`, and
``docs/ros_interface.md`` lists it (:func:`markdown_table`). The declaration and its
check: :mod:`pea_stage.param_spec` (types: ``double`` accepts integers too). Positions
in parameters are in µm (names end in ``_um``) because the published gains are defined
in µm; everything on topics is SI (m, m/s, V).

Written elsewhere, once, and read here: the backends' options and the safety layer's
(the fields of PiGcsOptions, DaqOptions, SafetyConfig, :func:`option_specs`), and the
defaults of the position-only laws' gains (``robust.*``, ``pid_ff.*``, ``irc_pi.*``,
``sign_smc.*``), read at import from the laws' 10 kHz params files
``config/controller/<law>_10khz.yaml`` (:func:`pea_stage.presets.law_gains`; a missing
or unreadable file, or a gain it lacks, is a PresetError naming the file).
"""

from __future__ import annotations

from dataclasses import replace

from .backends.nidaqmx_options import DaqOptions
from .backends.pi_gcs_options import PiGcsOptions
from .backends.safety_config import SafetyConfig
from .core.errors import ParameterError
from .core.gains import THESIS
from .core.laws import COMPILED_LAWS, LAW_NAMES
from .core.robust_ntsmc import DISCRETISATIONS
from .param_spec import (BOOL, DOUBLE, DOUBLE_ARRAY, INTEGER, STRING, STRING_ARRAY,  # noqa: F401
                         ParamSpec, _d, _i, _s, check, option_specs)
from .presets import LAW_PREFIXES, PresetError, law_gains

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
    *option_specs("safety", SafetyConfig, label=False),
    _d("recovery_backoff_s", 0.1, "s (wall)", "after a backend fault: the first "
       "on_error retry waits this long, then twice as long each time", 0.0, 60.0, ro=True),
    _d("recovery_backoff_max_s", 5.0, "s (wall)", "the longest wait between two on_error "
       "retries", 0.0, 600.0, ro=True),
    _d("diagnostics_period", 1.0, "s (wall)", "period of the plant's /diagnostics "
       "(also sent at every safety state change)", 0.01, 60.0, ro=True),
    *option_specs("pi_gcs", PiGcsOptions),  # pea_stage/backends/pi_gcs_options.py
    *option_specs("nidaqmx", DaqOptions),  # pea_stage/backends/nidaqmx_options.py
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
       "joiners, lost messages: the controller answers a re-sent state it has computed "
       "with its command again; a finished run goes quiet)", 0.001, 60.0),
    *PLANT_BACKEND,
    *RT_OPTIONS,
)

_TUNED = {law: law_gains(law, 10_000.0) for law in LAW_PREFIXES}  # (gains, file)


def _g(law, name, unit, description, lo=None, hi=None, *, gt=False, kind=DOUBLE, choices=()):
    """``<prefix>.<name>`` of a position-only law, its default from the law's 10 kHz file."""
    gains, path = _TUNED[law]
    spec = ParamSpec(f"{LAW_PREFIXES[law]}.{name}", kind, gains.get(name), unit,
                     f"{law}: {description}", lo, hi, choices, exclusive_minimum=gt)
    if name not in gains:
        raise PresetError(f"{path}: no {spec.name}, the default of that parameter")
    try:
        return replace(spec, default=check(spec, gains[name]))
    except ParameterError as error:
        raise PresetError(f"{path}: {error}") from None


ROBUST: tuple[ParamSpec, ...] = tuple(_g("robust_ntsmc", *row[:-1], **row[-1]) for row in (
    ("control_bandwidth_hz", "Hz", "ω_c/2π of the linearised error dynamics e'' + 2ζω_c e' "
     "+ ω_c² e = 0", 0.0, 1e5, dict(gt=True)),
    ("damping", "-", "ζ of those error dynamics", 0.0, 100.0, dict(gt=True)),
    ("exponent_n", "-", "N = α1, α2 = N/(2 − N); 0 < N <= 1 (N < 1: finite time)", 0.0, 1.0,
     dict(gt=True)),
    ("error_scale_um", "µm", "the error at which the power-law gains equal the linear ones "
     "(ω_c², 2ζω_c)", 0.0, 1e4, dict(gt=True)),
    ("observer_bandwidth_hz", "Hz", "ω_o/2π of the extended state observer, all poles at "
     "exp(−ω_o T) (quasi_static: the static disturbance observer, <= 29 Hz, or 0.1 × "
     "rate_hz with nyquist_zero)", 0.0, 1e5,
     dict(gt=True)),
    ("extended_states", "-", "extended states of the observer: 1 (f) or 2 (f and f')", 1, 2,
     dict(kind=INTEGER)),
    ("k1", "-", "reaching gain of sig^β1(s) (0 with k2 = eta2 = 0: reaching law off)", 0.0,
     1e9, {}),
    ("k2", "-", "reaching gain of sig^β2(s)", 0.0, 1e9, {}),
    ("rho3", "-", "β1 = 1 − 1/ρ3, β2 = 1 + 1/ρ3, ρ3 > 1", 1.0, 1e6, dict(gt=True)),
    ("eta2", "µm/s³", "switching gain of the reaching law (implicit: no chattering)", 0.0,
     1e9, {}),
    ("b0_scale", "-", "the input gain the law assumes, as a factor of model.b0", 0.0, 100.0,
     dict(gt=True)),
    ("discretisation", "-", "dynamic (the fast loop, ≈ 10 kHz) or quasi_static (a rate "
     "below twice the 522 Hz resonance, e.g. 1 kHz)", None, None,
     dict(kind=STRING, choices=DISCRETISATIONS)),
    ("delay_samples", "samples", "the known loop delay the observer predicts across (0: "
     "none; fractional allowed)", 0.0, 8.0, {}),
    ("notch_hz", "Hz", "the measurement's notch on a second mode the sensor sees (0: none; "
     "below 0.45 × rate_hz)", 0.0, 1e5, {}),
    ("notch_damping", "-", "ζ of the notch's poles: its width (−3 dB over ≈ ±ζ·notch_hz)",
     0.0, 10.0, dict(gt=True)),
    ("nyquist_zero", "-", "the measurement averaged over two samples: a zero at Nyquist for "
     "a first mode near it (quasi_static at 1 kHz; not with a notch)", None, None,
     dict(kind=BOOL)),
    ("gain_adaptation_s", "s", "time constant of the input-gain adaptation: the assumed "
     "gain follows the stage's while the input moves (0: off; dynamic only)", 0.0, 1e4, {}),
))
BASELINES: tuple[ParamSpec, ...] = (
    _g("pid_ff", "kp", "V/µm", "proportional gain", 0.0, 1e3),
    _g("pid_ff", "ki", "V/(µm·s)", "integral gain", 0.0, 1e6),
    _g("pid_ff", "kd", "V·s/µm", "derivative gain, on the filtered difference of the "
       "measured position", 0.0, 1e3),
    _g("pid_ff", "derivative_cutoff_hz", "Hz", "cut-off of that filter (below Nyquist)",
       0.0, 1e5, gt=True),
    _g("irc_pi", "irc_gain", "V/(µm·s)", "gain k of the IRC integrator", 0.0, 1e7, gt=True),
    _g("irc_pi", "feedthrough", "µm/V", "feedthrough D' (> the static gain b0/a0)", 0.0, 1e4,
       gt=True),
    _g("irc_pi", "kp", "-", "proportional gain of the outer PI", 0.0, 1e3),
    _g("irc_pi", "ki", "1/s", "integral gain of the outer PI", 0.0, 1e7),
    _g("sign_smc", "lam", "1/s", "λ of s = e' + λe", 0.0, 1e7, gt=True),
    _g("sign_smc", "k_switch", "V", "switching gain K of −K·sgn(s)", 0.0, 1e3, gt=True),
    _g("sign_smc", "observer_bandwidth_hz", "Hz", "ω_o/2π of its velocity observer", 0.0,
       1e5, gt=True),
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
              choices=("step", "step_series", "complex", "sine", "triangle", "sawtooth"),
              read_only=True),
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
    _d("sawtooth.low_um", 0.0, "µm", "sawtooth (a raster's fast axis) low level", -1e4, 1e4,
       ro=True),
    _d("sawtooth.high_um", 20.0, "µm", "sawtooth high level", -1e4, 1e4, ro=True),
    _d("sawtooth.frequency_hz", 1.0, "Hz", "sawtooth lines per second", 0.0, 1e4, gt=True,
       ro=True),
    _d("sawtooth.rise", 0.9, "-", "the share of each line rising linearly (the rest: a "
       "smooth flyback)", 0.5, 0.99, ro=True),
    _d("sawtooth.duration", 10.0, "s", "experiment length", 0.0, 1e6, gt=True, ro=True),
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


_EXPERIMENT_PREFIXES = ("step.", "step_series.", "complex.", "sine.", "triangle.",
                        "sawtooth.")
_LIVE_LAW_PREFIXES = tuple(f"{prefix}." for prefix in LAW_PREFIXES.values())
# The in-process fast loop (nodes/stage.py): the controller's position-only laws and
# limits, the trajectory's experiments and the plant's initial state, declared there
# once and taken here by name; only the gains change live (at a sample boundary).
_STAGE_RT_DEFAULTS = {"rt.sched_fifo_priority": 50, "rt.lock_memory": True}  # as ros2_control
STAGE: tuple[ParamSpec, ...] = (
    ParamSpec("law", STRING, "robust_ntsmc", "-", "the position-only law the fast loop "
              "runs (compiled): robust_ntsmc (dynamic discretisation), pid_ff, irc_pi, "
              "sign_smc", choices=COMPILED_LAWS, read_only=True),
    *(replace(spec, read_only=not spec.name.startswith(_LIVE_LAW_PREFIXES)
              or spec.name == "robust.discretisation")
      for spec in _named(CONTROLLER, lambda n: n in (
          "rate_hz", "u_min", "u_max", "slew_rate", "safe_voltage", "diagnostics_period",
          "joint_name") or n.startswith(_LIVE_LAW_PREFIXES + ("model.", "rt.")))
      if not spec.name.startswith("rt.")),
    *(replace(spec, default=_STAGE_RT_DEFAULTS.get(spec.name, spec.default),
              description=spec.description + (
                  " (the stage node asks for it by default: set 0 / false to run without)"
                  if spec.name in _STAGE_RT_DEFAULTS else ""))
      for spec in RT_OPTIONS),
    _s("backend", "sim", "the device the compiled loop reads and writes: sim (the "
       "simulated stage of `stage`) or nidaqmx (an NI-DAQmx analog chain, hardware-timed "
       "single point, options nidaqmx.*); any other backend (pi_gcs, an entry point) has "
       "no compiled read/write and is refused, naming the plant node as its path"),
    *_named(PLANT, lambda n: n.startswith("nidaqmx.")),
    _d("nidaqmx.watchdog_s", 0.02, "s", "the DAQ's hardware watchdog: the AO goes to "
       "safe_voltage when the loop has not reset it for this long (a stalled or killed "
       "process); 0: not armed", 0.0, 10.0, ro=True),
    _s("reference_source", "topic", "topic: references streamed on `reference` "
       "(trajectory_msgs/JointTrajectory chunks, from the trajectory node or any "
       "application), the position held between trajectories; parameters: the "
       "experiment of the experiment.* parameters from sample 0", ("topic", "parameters")),
    ParamSpec("exit_after_experiment", BOOL, False, "-", "exit 0 once one experiment is "
              "done (reference_source parameters: its last sample; topic: the first "
              "trajectory's experiment_done); false: run until SIGINT/SIGTERM or ~/stop",
              read_only=True),
    _d("reference_grace_s", 0.1, "s", "an open trajectory without a point for longer "
       "than this is dry: the last point held, each sample flagged ref = 2 and counted "
       "(shorter gaps are held unflagged: the end of a trajectory before its "
       "experiment_done arrives)", 0.0, 60.0, gt=True, ro=True),
    _d("reference_timeout_s", 1.0, "s", "a dry trajectory is abandoned after this long "
       "without a point: the position stays held, the rest of it is ignored", 0.0, 3600.0,
       gt=True, ro=True),
    *_named(TRAJECTORY, lambda n: n == "experiment" or n.startswith(_EXPERIMENT_PREFIXES)),
    *_named(PLANT, lambda n: n in ("initial_position_um", "initial_velocity_um_s")),
    _s("stage", "realistic", "backend sim: the simulated stage, a preset of config/stages "
       "(name) or a stage YAML path"),
    _d("spin_us", -1.0, "µs", "the loop sleeps (absolute, CLOCK_MONOTONIC) to this long "
       "before each deadline, then spins to it (< 0: chosen from the period, "
       "pea_stage.backends.rt_clock.spin_ns_for); backend sim only (a DAQ paces the loop "
       "on its sample clock)", -1.0, 1e6, ro=True),
    _d("late_threshold_us", 10.0, "µs", "a sample woken later than this after its "
       "deadline counts as late", 0.0, 1e6, ro=True),
    ParamSpec("samples_per_message", INTEGER, 100, "-", "records per message on samples "
              "(std_msgs/Float64MultiArray; docs/ros_interface.md)", 1, 100000,
              read_only=True),
    ParamSpec("state_decimation", INTEGER, 10, "-", "measured_state carries every n-th "
              "sample (10 at 10 kHz: 1 kHz for live viewers; samples carries all)", 1,
              100000, read_only=True),
    _s("learning.file", "", "a learned file (the learn tool's: a scan, its design, the pass "
       "learned so far) for this rate and `stage` (on a DAQ: the stage file it was made "
       "for); the streamed trajectories (or the experiment) that repeat its scan learn "
       "pass by pass (docs/learning.md); a file for another rate or stage stops the node "
       "(exit 2); \"\": no learning", unit="path"),
    _s("hysteresis_feedforward", "", "the inverse of a Bouc–Wen hysteresis added to the "
       "law's output: \"\" none; stage: `stage`'s (the simulated stage's own, or on a DAQ "
       "the stage file named there); or a stage YAML path (identify's fit)", unit="path"),
    ParamSpec("learning.save", BOOL, True, "-", "write the learned pass back to "
              "learning.file when a learned trajectory ends (and at exit)", read_only=True),
    ParamSpec("start_subscribers", INTEGER, 0, "-", "start the loop only once samples "
              "has this many matched subscribers (and 0.5 s more), so that a recorder "
              "misses nothing", 0, 100, read_only=True),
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
