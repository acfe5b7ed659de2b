"""NTSMC gains, their design rules (SPEC section 2), and the named presets.

Hard rules (a violation raises :class:`ParameterError`):
  c1, c2, k1, k2 > 0;  0 < α1 < 2;  α2 = α1 / (2 − α1);
  β1 = 1 − 1/ρ3 and β2 = 1 + 1/ρ3 for one ρ3 > 1  (so 0 < β1 < 1 < β2 < 2,
  β1 + β2 = 2);  η2 ≥ 0.
Advisory rule (reported by :func:`design_report`, not enforced, because the
published preset breaks it): α1 = N with 0 < N < 1 for finite-time convergence.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

from .errors import ParameterError

RULE_TOLERANCE = 1e-3  # relative tolerance on the equality rules (α2, β1 + β2)


@dataclass(frozen=True)
class NtsmcGains:
    c1: float
    c2: float
    alpha1: float
    alpha2: float
    k1: float
    k2: float
    beta1: float
    beta2: float
    eta2: float

    def __post_init__(self) -> None:
        validate(self)

    @property
    def exponent_n(self) -> float:
        return self.alpha1

    @property
    def rho3(self) -> float:
        return 1.0 / (1.0 - self.beta1)

    def as_dict(self) -> dict[str, float]:
        return asdict(self)

    @classmethod
    def from_mapping(cls, values: dict) -> "NtsmcGains":
        names = [f.name for f in fields(cls)]
        missing = [n for n in names if n not in values]
        if missing:
            raise ParameterError(missing[0], None, "a number (the gain is missing)")
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise ParameterError(unknown[0], values[unknown[0]], f"one of {names}")
        return cls(**{n: _number(n, values[n]) for n in names})


def _number(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(name, value, "a number")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(name, value, "a finite number")
    return value


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= RULE_TOLERANCE * max(abs(b), 1e-12)


def validate(gains: NtsmcGains) -> None:
    """Raise :class:`ParameterError` naming the first gain that breaks a hard rule."""
    for name in ("c1", "c2", "alpha1", "alpha2", "k1", "k2", "beta1", "beta2", "eta2"):
        _number(name, getattr(gains, name))
    for name in ("c1", "c2", "k1", "k2"):
        if not getattr(gains, name) > 0.0:
            raise ParameterError(name, getattr(gains, name), "> 0")
    if not 0.0 < gains.alpha1 < 2.0:
        raise ParameterError("alpha1", gains.alpha1, "0 < alpha1 < 2 (alpha1 = N)")
    expected_alpha2 = gains.alpha1 / (2.0 - gains.alpha1)
    if not _close(gains.alpha2, expected_alpha2):
        raise ParameterError(
            "alpha2", gains.alpha2, f"alpha1/(2 - alpha1) = {expected_alpha2:.6g}"
        )
    if not 0.0 < gains.beta1 < 1.0:
        raise ParameterError("beta1", gains.beta1, "0 < beta1 < 1 (beta1 = 1 - 1/rho3, rho3 > 1)")
    expected_beta2 = 2.0 - gains.beta1
    if not _close(gains.beta2, expected_beta2):
        raise ParameterError(
            "beta2", gains.beta2, f"1 + 1/rho3 = 2 - beta1 = {expected_beta2:.6g}"
        )
    if gains.eta2 < 0.0:
        raise ParameterError("eta2", gains.eta2, ">= 0 (and >= sup|p'|)")


def reaching_time_bound(gains: NtsmcGains) -> float:
    """T_r ≤ π ρ3 / sqrt(ρ1 ρ2), ρ1 = k1 √2^(β1+1), ρ2 = k2 √2^(β2+1), in s."""
    rho1 = gains.k1 * math.sqrt(2.0) ** (gains.beta1 + 1.0)
    rho2 = gains.k2 * math.sqrt(2.0) ** (gains.beta2 + 1.0)
    return math.pi * gains.rho3 / math.sqrt(rho1 * rho2)


def design_report(gains: NtsmcGains) -> dict[str, object]:
    """The design quantities of SPEC section 2 and whether the advisory rule holds."""
    return {
        "N": gains.exponent_n,
        "rho3": gains.rho3,
        "finite_time": 0.0 < gains.exponent_n < 1.0,
        "reaching_time_bound_s": reaching_time_bound(gains),
    }


THESIS = NtsmcGains(
    c1=6.0, c2=6.0, alpha1=7 / 6, alpha2=7 / 5,
    k1=1.0, k2=1.0, beta1=7 / 8, beta2=9 / 8, eta2=0.2,
)
"""The published gains (N = 7/6 > 1: not finite-time by the paper's own rule)."""

FINITE_TIME = NtsmcGains(
    c1=6.0, c2=6.0, alpha1=5 / 6, alpha2=5 / 7,
    k1=1.0, k2=1.0, beta1=7 / 8, beta2=9 / 8, eta2=0.2,
)
"""As THESIS but N = 5/6 < 1 (α2 = 5/7), which satisfies the finite-time rule."""
