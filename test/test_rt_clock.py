"""rt_clock.spin_ns_for: the spin before each deadline chosen from the period."""

import pytest

from pea_stage.backends.rt_clock import SPIN_MAX_NS, SPIN_PERIOD_FRACTION, spin_ns_for
from pea_stage.core.errors import ParameterError


@pytest.mark.parametrize("rate_hz, spin_ns", [(1_000.0, 50_000), (10_000.0, 50_000),
                                              (20_000.0, 35_000), (50_000.0, 14_000),
                                              (100_000.0, 7_000)])
def test_spin_of_the_rates(rate_hz, spin_ns):
    assert spin_ns_for(int(round(1e9 / rate_hz))) == spin_ns


@pytest.mark.parametrize("period_ns", [1, 999, 20_000, 50_000, 71_428, 100_000, 10**9])
def test_spin_leaves_room_in_the_period(period_ns):
    spin = spin_ns_for(period_ns)
    assert isinstance(spin, int)
    assert 0 <= spin <= SPIN_MAX_NS
    assert spin <= SPIN_PERIOD_FRACTION * period_ns
    assert period_ns - spin >= (1.0 - SPIN_PERIOD_FRACTION) * period_ns - 1  # slept through


def test_spin_is_monotonic_in_the_period():
    periods = range(1_000, 200_000, 997)
    spins = [spin_ns_for(p) for p in periods]
    assert spins == sorted(spins)


@pytest.mark.parametrize("period_ns", [0, -50_000, float("nan"), True])
def test_spin_refuses_a_period_that_is_not_positive(period_ns):
    with pytest.raises(ParameterError, match="period_ns"):
        spin_ns_for(period_ns)
