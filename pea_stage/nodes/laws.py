"""Build the controller's control law and limits from a checked configuration.

Pure Python (no rclpy), so the validation the controller node runs on a live change
is testable on its own. Raises :class:`ParameterError` naming the offending parameter.
"""

from __future__ import annotations

from ..core.errors import ParameterError
from ..core.gains import NtsmcGains
from ..core.model import StageModel
from ..core.ntsmc import SampledNtsmc
from ..core.pid import Pid, PidGains
from ..core.quasi_static import QuasiStaticNtsmc

GAIN_NAMES = ("c1", "c2", "alpha1", "alpha2", "k1", "k2", "beta1", "beta2", "eta2")


def _prefixed(error: ParameterError, prefix: str) -> ParameterError:
    return ParameterError(prefix + error.name, error.value, error.allowed)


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
    if law == "pid":
        try:
            gains = PidGains(config["pid.kp"], config["pid.ki"], config["pid.kd"])
        except ParameterError as error:
            raise _prefixed(error, "pid.") from None
        return Pid(gains, period=period, u_min=config["u_min"], u_max=config["u_max"],
                   feedforward=config["pid.feedforward"], model=model)
    try:
        gains = NtsmcGains.from_mapping({n: config[f"ntsmc.{n}"] for n in GAIN_NAMES})
    except ParameterError as error:
        raise _prefixed(error, "ntsmc.") from None
    if law == "ntsmc":
        return SampledNtsmc(gains, model, period=period)
    try:
        return QuasiStaticNtsmc(gains, model, period=period, ki=config["quasi_static.ki"],
                                kp=config["quasi_static.kp"], u_min=config["u_min"],
                                u_max=config["u_max"])
    except ParameterError as error:
        raise _prefixed(error, "quasi_static.") from None
