"""Fault injection of the GCS emulator: which faults are on (:class:`Faults`), their
text forms (``delay_ms=200 garbage``) and a schedule of them (:class:`ScheduledFault`,
``drop@5+1``)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import NamedTuple

from ..core.errors import ParameterError


@dataclass
class Faults:
    """Faults to inject; all off by default.

    drop: close every connection now and each new one at once while set.
    delay_ms: every reply is sent this long after its query (in order); the commands
    themselves are executed on arrival, as on a link whose replies are slow (a
    client that times out and sends ``SVA`` without waiting still moves the stage).
    garbage: every reply is replaced by a line of random printable characters.
    error: every ERR? answers this code while set (0: off); see also
    :meth:`GcsEmulator.inject_error` for a one-shot code.
    stall: TSP? and POS? keep returning the value they had when the stall began.
    """

    drop: bool = False
    delay_ms: float = 0.0
    garbage: bool = False
    error: int = 0
    stall: bool = False

    KINDS = ("drop", "delay_ms", "garbage", "error", "stall")

    def __post_init__(self) -> None:
        for name in ("drop", "garbage", "stall"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(f"faults.{name}", getattr(self, name), "true or false")
        if isinstance(self.delay_ms, bool) or not isinstance(self.delay_ms, (int, float)) or \
                not (math.isfinite(self.delay_ms) and 0 <= self.delay_ms <= 600_000):
            raise ParameterError("faults.delay_ms", self.delay_ms, "a delay in 0..600000 ms")
        if isinstance(self.error, bool) or not isinstance(self.error, int):
            raise ParameterError("faults.error", self.error, "an integer GCS error code (0: off)")
        self.delay_ms = float(self.delay_ms)

    def active(self) -> dict:
        """The faults that are on, {name: value}."""
        return {k: v for k, v in asdict(self).items() if v}


def _fault_value(kind: str, text: str | None):
    """The value of fault ``kind`` from its text form (None: the 'on' value)."""
    if kind in ("drop", "garbage", "stall"):
        if text is None or text.lower() in ("1", "true", "on", "yes"):
            return True
        if text.lower() in ("0", "false", "off", "no"):
            return False
        raise ParameterError(f"fault {kind}", text, "on/off (1/0, true/false)")
    delay = kind == "delay_ms"
    if text is None:
        raise ParameterError(f"fault {kind}", text,
                             "a value: delay_ms=MS" if delay else "a value: error=CODE")
    try:
        return float(text) if delay else int(text)
    except ValueError:
        raise ParameterError(f"fault {kind}", text,
                             "a number of ms" if delay else "an integer code") from None


def parse_fault_assignments(text: str) -> dict:
    """``"delay_ms=200 garbage"`` → {"delay_ms": 200.0, "garbage": True}; a bare name
    switches a flag on; ``error=0``, ``drop=0`` switch off."""
    out = {}
    for item in text.split():
        kind, _, value = item.partition("=")
        kind = "delay_ms" if kind == "delay" else kind
        if kind not in Faults.KINDS:
            raise ParameterError("fault", kind, f"one of {', '.join(Faults.KINDS)}")
        out[kind] = _fault_value(kind, value if _ else None)
    Faults(**out)  # validates the values
    return out


class ScheduledFault(NamedTuple):
    """Fault ``kind`` set to ``value`` from ``start_s`` for ``duration_s`` (None: for
    good), the times counted from the first GCS connection."""

    kind: str
    value: object
    start_s: float
    duration_s: float | None


def parse_fault_spec(spec: str) -> ScheduledFault:
    """``KIND[=VALUE]@START[+DURATION]``, times in s after the first connection, e.g.
    ``drop@5+1``, ``delay_ms=200@3+2``, ``error=302@4``, ``stall@2+1``."""
    allowed = "KIND[=VALUE]@START_S[+DURATION_S], e.g. drop@5+1 or delay_ms=200@3+2"
    body, at, when = spec.partition("@")
    if not at:
        raise ParameterError("--fault", spec, allowed)
    start_text, plus, duration_text = when.partition("+")
    try:
        start = float(start_text)
        duration = float(duration_text) if plus else None
    except ValueError:
        raise ParameterError("--fault", spec, allowed) from None
    if not (math.isfinite(start) and start >= 0) or \
            (duration is not None and not (math.isfinite(duration) and duration > 0)):
        raise ParameterError("--fault", spec, allowed + " (START >= 0, DURATION > 0)")
    if not body or " " in body:
        raise ParameterError("--fault", spec, allowed)
    ((kind, value),) = parse_fault_assignments(body).items()
    return ScheduledFault(kind, value, start, duration)


__all__ = ["Faults", "ScheduledFault", "parse_fault_assignments", "parse_fault_spec"]
