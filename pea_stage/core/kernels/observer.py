"""The extended state observer's step, the one the compiled laws (robust_ntsmc, sign_smc)
and :class:`~pea_stage.core.estimators.ExtendedStateObserver` run: a current estimator on a
4-state model (zero-padded for 3 states) of run i. Its design (φ, Γ, L):
:class:`~pea_stage.core.estimators.ExtendedStateObserver`. Units: µm, µm/s, µm/s², V.
"""

from __future__ import annotations

from ..jit import kernel


@kernel
def observer_step(i, y, u, first, phi, gamma, gain, z):
    """One sample of a 4-state current estimator (the ESO, zero-padded for 3 states) for
    run i: predict with the held input u, correct with the measured y; the first sample
    sets x̂ = y and the rest 0."""
    if first:
        z[0, i], z[1, i], z[2, i], z[3, i] = y, 0.0, 0.0, 0.0
        return
    z0, z1, z2, z3 = z[0, i], z[1, i], z[2, i], z[3, i]
    p0 = phi[0, 0, i] * z0 + phi[0, 1, i] * z1 + phi[0, 2, i] * z2 + phi[0, 3, i] * z3 \
        + gamma[0, i] * u
    innovation = y - p0
    for r in range(1, 4):
        z[r, i] = (phi[r, 0, i] * z0 + phi[r, 1, i] * z1 + phi[r, 2, i] * z2
                   + phi[r, 3, i] * z3 + gamma[r, i] * u) + gain[r, i] * innovation
    z[0, i] = p0 + gain[0, i] * innovation


__all__ = ["observer_step"]
