"""One process per DAQ device (pea_stage.backends.device_claim): a second claim is refused
naming the owner, and a killed owner leaves the device free."""

import os
import signal
import subprocess
import sys
import time

import pytest

from pea_stage.backends.device_claim import DeviceClaim
from pea_stage.backends.errors import BackendRefused


def test_a_second_claim_of_the_same_device_is_refused_until_the_first_is_released(tmp_path):
    library = str(tmp_path / "libfake.so")
    first = DeviceClaim("nidaqmx", "Dev1", library)
    with pytest.raises(BackendRefused, match=rf"device Dev1 is in use by process {os.getpid()}"):
        DeviceClaim("nidaqmx", "Dev1", library)
    other = DeviceClaim("nidaqmx", "Dev2", library)  # another device: free
    first.release()
    DeviceClaim("nidaqmx", "Dev1", library).release()
    other.release()


def test_a_killed_owner_leaves_the_device_free(tmp_path):
    library = str(tmp_path / "libfake.so")
    code = ("import sys, time; from pea_stage.backends.device_claim import DeviceClaim; "
            f"c = DeviceClaim('nidaqmx', 'Dev1', {library!r}); print('held', flush=True); "
            "time.sleep(60)")
    owner = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                             env=os.environ | {"PYTHONPATH": os.getcwd()})
    try:
        assert owner.stdout.readline().strip() == "held"
        with pytest.raises(BackendRefused, match=f"in use by process {owner.pid}"):
            DeviceClaim("nidaqmx", "Dev1", library)
    finally:
        owner.send_signal(signal.SIGKILL)
        owner.wait(timeout=10)
    deadline = time.monotonic() + 5.0
    while True:  # the kernel drops the lock with the process
        try:
            DeviceClaim("nidaqmx", "Dev1", library).release()
            break
        except BackendRefused:
            assert time.monotonic() < deadline, "the killed owner's claim was not released"
            time.sleep(0.05)
