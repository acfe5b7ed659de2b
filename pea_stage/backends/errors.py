"""Errors of the backends subpackage: one clear message each."""

from ..core.errors import ParameterError


class BackendError(Exception):
    """A backend cannot do what was asked; the message says what and why."""


class BackendUnavailable(BackendError):
    """What the backend needs is missing (a driver, a library, a device): refuse to start."""


class BackendFault(BackendError):
    """A running backend failed (lost connection, time-out, device error, bad reply).

    ``code`` is the device's own error code where it has one, ``recoverable`` whether a
    reconnect or a reset may clear it.
    """

    def __init__(self, message: str, *, code: int | None = None,
                 recoverable: bool = True) -> None:
        super().__init__(message)
        self.code = code
        self.recoverable = recoverable


class BackendRefused(ParameterError):
    """The backend named by a node's ``backend`` parameter cannot start (exit 2)."""

    def __init__(self, name: str, reason: str) -> None:
        super().__init__("backend", name, "a backend that starts")
        self.reason = reason

    def __str__(self) -> str:
        return f"backend = {self.value!r} cannot start: {self.reason}"
