"""The core's errors (pea_stage.core.errors): a ParameterError crosses a process pool
with its message and fields."""

import pickle
from concurrent.futures import ProcessPoolExecutor

import pytest

from pea_stage.core.errors import ParameterError
from pea_stage.core.robust_ntsmc import RobustDesign


def _refused():
    RobustDesign(nyquist_zero=True, notch_hz=300.0)


def test_a_parameter_error_pickles_whole():
    error = ParameterError("rate_hz", -1.0, "a rate > 0 Hz")
    copy = pickle.loads(pickle.dumps(error))
    assert type(copy) is ParameterError and str(copy) == str(error)
    assert (copy.name, copy.value, copy.allowed) == ("rate_hz", -1.0, "a rate > 0 Hz")


def test_a_refusal_in_a_worker_process_arrives_with_its_text():
    with ProcessPoolExecutor(1) as pool:
        with pytest.raises(ParameterError, match="nyquist_zero = True is invalid.*one filter"):
            pool.submit(_refused).result(timeout=60)
