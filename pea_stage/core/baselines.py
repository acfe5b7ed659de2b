"""The baseline laws by name, built from a mapping of gain names to values.

``make_baseline(name, gains, period=...)`` builds one of :data:`BASELINE_LAWS` from
a mapping such as the gains of the law's params file (the ``<name>.*`` parameters of
config/controller/<name>_<10khz|1khz>.yaml, :func:`pea_stage.presets.law_gains`), so
the benchmark, the tuning script and the controller node build them the same way.
Every baseline uses the measured position only.
"""

from __future__ import annotations

import math
from typing import Mapping

from .damping import IrcGains, IrcPi
from .errors import ParameterError
from .model import StageModel
from .position_pid import PositionPid, PositionPidGains
from .sign_smc import SignSmc, SignSmcGains

BASELINE_LAWS = {
    "pid_ff": (PositionPid, PositionPidGains),
    "irc_pi": (IrcPi, IrcGains),
    "sign_smc": (SignSmc, SignSmcGains),
}
"""name → (law class, gains class)."""

DEFAULT_LIMITS_V = (-4.0, 20.0)  # the realistic stage's amplifier limits (config/stages)


def make_baseline(name: str, gains: Mapping[str, float] | None = None, *, period: float,
                  model: StageModel = StageModel(), u_min: float = DEFAULT_LIMITS_V[0],
                  u_max: float = DEFAULT_LIMITS_V[1], slew_rate: float = math.inf):
    """The baseline ``name`` with ``gains`` (missing gains take their defaults).

    ``slew_rate`` (V/s): the drive's, for the law that limits its own rate to it
    (sign_smc: its observer must know the voltage the drive can follow); the
    linear laws move u smoothly and ignore it."""
    if name not in BASELINE_LAWS:
        raise ParameterError("law", name, f"one of {', '.join(BASELINE_LAWS)}")
    law_class, gains_class = BASELINE_LAWS[name]
    values = gains_class.from_mapping(dict(gains or {}))
    extra = {"slew_rate": slew_rate} if law_class is SignSmc else {}
    return law_class(values, period=period, model=model, u_min=u_min, u_max=u_max, **extra)


__all__ = ["BASELINE_LAWS", "DEFAULT_LIMITS_V", "make_baseline"]
