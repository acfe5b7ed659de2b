import math

from hypothesis import given
from hypothesis import strategies as st

from pea_stage.core.signed_power import sgn, sig

reals = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
exponents = st.floats(min_value=0.0, max_value=3.0)


@given(reals, exponents)
def test_sig_is_odd(z, a):
    assert sig(-z, a) == -sig(z, a)


@given(reals, exponents)
def test_sig_magnitude_and_sign(z, a):
    assert math.isclose(abs(sig(z, a)), abs(z) ** a if z != 0 else 0.0, rel_tol=1e-12)
    if sig(z, a) != 0.0:  # |z|**a may underflow to 0 for tiny z
        assert sgn(sig(z, a)) == sgn(z)


@given(st.floats(min_value=0.05, max_value=3.0))
def test_sig_is_continuous_at_zero_for_positive_exponents(a):
    for eps in (1e-6, 1e-9, 1e-12):
        assert abs(sig(eps, a)) <= eps ** a * (1 + 1e-12)
    assert abs(sig(1e-300, a)) < 1e-12
    assert sig(0.0, a) == 0.0


def test_sig_zero_exponent_is_sign():
    assert sig(3.0, 0.0) == 1.0 and sig(-2.0, 0.0) == -1.0 and sig(0.0, 0.0) == 0.0
    assert sgn(0.0) == 0.0 and sgn(-1e-300) == -1.0
