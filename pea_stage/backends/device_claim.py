"""One process per device: an advisory lock that a second stage node (or any process of
this package) opening the same DAQ device meets before it touches the device.

NI-DAQmx itself refuses a second task on lines in use (−50103), but not every driver or
emulator does, and a second owner must not reset or disarm the first one's chain. The
lock is ``flock`` on a file named after the device and the driver library in the temp
folder: the kernel releases it when its process ends, SIGKILL included, so a crashed node
never leaves the device claimed.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import tempfile
from pathlib import Path

from .errors import BackendRefused


class DeviceClaim:
    """The claim of ``device`` (e.g. 'Dev1') of the driver at ``library`` for this
    process; :meth:`release` (or the process's end) gives it up."""

    def __init__(self, backend: str, device: str, library: str) -> None:
        key = hashlib.sha256(f"{os.path.realpath(library)}\0{device}".encode()).hexdigest()
        self.path = Path(tempfile.gettempdir()) / f"pea_stage-device-{key[:16]}.lock"
        self._fd: int | None = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            owner = os.pread(self._fd, 200, 0).decode("utf-8", "replace").strip()
            self.release()
            raise BackendRefused(backend, f"device {device} is in use by {owner or 'another process'}"
                                 " (one stage node or plant per device: stop it first)") from None
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, f"process {os.getpid()}".encode(), 0)

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the file releases the lock
            self._fd = None


__all__ = ["DeviceClaim"]
