"""The control laws by name: the one registry every list of law names derives from,
and the factory that builds a law from a checked configuration.

Pure Python (no rclpy), so the validation the controller node runs on a live change
is testable on its own. Raises :class:`ParameterError` naming the offending parameter.

:data:`LAWS` names each law, what it measures (:func:`needs_velocity`) and whether
it has a compiled per-run kernel (the batch loop, Monte Carlo, tuning and the fast
loop run those). ``ntsmc``, ``ntsmc_1khz`` and ``pid`` with ``pid.kd`` > 0 use the
measured velocity; ``robust_ntsmc``, ``pid_ff``, ``irc_pi`` and ``sign_smc`` estimate
it from the measured position (the node passes v = NaN when ``measured_state``
carries no velocity), and ``pid`` with ``pid.kd`` = 0 does not use it (the node
passes 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from .baselines import BASELINE_LAWS, make_baseline
from .errors import ParameterError
from .gains import NtsmcGains
from .model import StageModel
from .ntsmc import SampledNtsmc
from .pid import Pid, PidGains
from .quasi_static import QuasiStaticNtsmc
from .robust_ntsmc import RobustDesign, RobustNtsmc


@dataclass(frozen=True)
class Law:
    """A law of the registry: its parameter prefix (``robust.``, ``pid_ff.`` …), whether
    it needs a measured velocity, whether it has a compiled per-run kernel, what it is
    (one line), and whether its ``update(x, v, reference, dt=None)`` takes the time
    since the previous update (``elapsed_aware``: a wall-clock loop passes the actual
    elapsed time; the others assume one period)."""

    name: str
    prefix: str
    needs_velocity: bool
    compiled: bool
    description: str
    elapsed_aware: bool = False


LAWS: dict[str, Law] = {law.name: law for law in (
    Law("ntsmc", "ntsmc.", True, False, "sampled NTSMC, exact-ZOH design for ≈ 10 kHz"),
    Law("ntsmc_1khz", "ntsmc.", True, False, "quasi-static NTSMC design stable at 1 kHz",
        elapsed_aware=True),
    Law("pid", "pid.", True, False, "PID baseline (a measured velocity only with pid.kd > 0)",
        elapsed_aware=True),
    Law("robust_ntsmc", "robust.", False, True, "robust NTSMC with an extended state "
        "observer (the compiled kernel: the dynamic discretisation)"),
    Law("pid_ff", "pid_ff.", False, True, "PID + feedforward + anti-windup"),
    Law("irc_pi", "irc_pi.", False, True, "integral resonant control + outer PI"),
    Law("sign_smc", "sign_smc.", False, True, "first-order sign SMC"),
)}
"""name → :class:`Law`, in the order the documentation lists them."""
LAW_NAMES = tuple(LAWS)
VELOCITY_LAWS = tuple(n for n, law in LAWS.items() if law.needs_velocity)  # pid: kd > 0
POSITION_ONLY_LAWS = tuple(n for n, law in LAWS.items() if not law.needs_velocity)
COMPILED_LAWS = tuple(n for n, law in LAWS.items() if law.compiled)
if set(POSITION_ONLY_LAWS) != {"robust_ntsmc", *BASELINE_LAWS}:
    raise RuntimeError("the registry's position-only laws differ from the baselines' table")

GAIN_NAMES = ("c1", "c2", "alpha1", "alpha2", "k1", "k2", "beta1", "beta2", "eta2")
ROBUST_NAMES = tuple(field.name for field in fields(RobustDesign))


def _prefixed(error: ParameterError, prefix: str) -> ParameterError:
    return ParameterError(prefix + error.name, error.value, error.allowed)


# names the core gives to what is a prefixed gain parameter of the node
_CORE_NAMES = {"bandwidth_hz": "observer_bandwidth_hz", "notch_hz": "notch_hz"}


def _renamed(error: ParameterError, prefix: str) -> ParameterError:
    if error.name in _CORE_NAMES:
        return ParameterError(prefix + _CORE_NAMES[error.name], error.value, error.allowed)
    return error


def needs_velocity(config: dict) -> bool:
    """Whether ``config['law']`` needs a measured velocity (pid: only if pid.kd > 0)."""
    law = config["law"]
    if law == "pid":
        return config["pid.kd"] > 0.0
    return LAWS[law].needs_velocity


def elapsed_aware(law: str) -> bool:
    """Whether law ``law``'s update takes ``dt``, the time since the previous update."""
    return LAWS[law].elapsed_aware


def velocity_refusal(law: str) -> str:
    """The one-line reason the controller gives for a law that needs a measured
    velocity when ``measured_state`` carries position only."""
    fix = ", ".join(POSITION_ONLY_LAWS[:-1]) + " or " + POSITION_ONLY_LAWS[-1]
    extra = " (pid.kd > 0 uses it; pid.kd = 0 does not)" if law == "pid" else ""
    return (f"law {law} needs a measured velocity{extra}; measured_state carries position "
            f"only (a position-only plant): use law {fix}")


def _slew(config: dict) -> float:
    rate = config.get("slew_rate", 0.0)
    return math.inf if rate == 0.0 else rate


def law_status(law) -> dict[str, float]:
    """What a law reports of its running state (the controller's /diagnostics): the
    robust NTSMC (dynamic) its assumed input gain, µm/(V·s²), and that gain over
    b0·b0_scale (1 until its input-gain adaptation moves it, docs/robust_ntsmc.md §11);
    the other laws nothing."""
    if isinstance(law, RobustNtsmc) and not law.quasi_static:
        return {"input_gain": law.input_gain, "input_gain_factor": law.input_gain / law.b0}
    return {}


def build_law(config: dict):
    """The law object for ``config['law']`` at period 1/rate_hz (µm, V inside)."""
    if not config["u_min"] < config["u_max"]:
        raise ParameterError("u_max", config["u_max"], f"> u_min = {config['u_min']}")
    if not config["u_min"] <= config["safe_voltage"] <= config["u_max"]:
        raise ParameterError("safe_voltage", config["safe_voltage"],
                             f"within [u_min, u_max] = [{config['u_min']}, {config['u_max']}]")
    period = 1.0 / config["rate_hz"]
    try:
        model = StageModel(config["model.a1"], config["model.a0"], config["model.b0"])
    except ParameterError as error:
        raise _prefixed(error, "model.") from None
    law = config["law"]
    limits = {"u_min": config["u_min"], "u_max": config["u_max"]}
    if law == "robust_ntsmc":
        try:
            design = RobustDesign(**{n: config[f"robust.{n}"] for n in ROBUST_NAMES})
        except ParameterError as error:
            raise _prefixed(error, "robust.") from None
        try:
            return RobustNtsmc(design, model, period=period, slew_rate=_slew(config),
                               **limits)
        except ParameterError as error:  # the observer's bandwidth (u_max, slew_rate:
            raise _renamed(error, "robust.") from None  # node parameters already)
    if law in BASELINE_LAWS:
        _, gains_class = BASELINE_LAWS[law]
        names = [field.name for field in fields(gains_class)]
        try:
            return make_baseline(law, {n: config[f"{law}.{n}"] for n in names},
                                 period=period, model=model, slew_rate=_slew(config),
                                 **limits)
        except ParameterError as error:
            if error.name in names:
                raise _prefixed(error, f"{law}.") from None
            raise _renamed(error, f"{law}.") from None
    if law == "pid":
        try:
            gains = PidGains(config["pid.kp"], config["pid.ki"], config["pid.kd"])
        except ParameterError as error:
            raise _prefixed(error, "pid.") from None
        return Pid(gains, period=period, feedforward=config["pid.feedforward"], model=model,
                   **limits)
    try:
        gains = NtsmcGains.from_mapping({n: config[f"ntsmc.{n}"] for n in GAIN_NAMES})
    except ParameterError as error:
        raise _prefixed(error, "ntsmc.") from None
    if law == "ntsmc":
        return SampledNtsmc(gains, model, period=period)
    try:
        return QuasiStaticNtsmc(gains, model, period=period, ki=config["quasi_static.ki"],
                                kp=config["quasi_static.kp"], **limits)
    except ParameterError as error:
        raise _prefixed(error, "quasi_static.") from None
