"""The live view's Foxglove WebSocket server (foxglove-sdk, in process), ROS-free.

:class:`LiveServer` owns a private foxglove Context, the channels of
:data:`~pea_stage.live.schemas.CHANNELS` (JSON with a JSON schema) and the server.
The node hands it the fast loop's records as they come (:meth:`publish_samples`,
every sample once), the stage's diagnostics (:meth:`publish_diagnostics`) and its
parameters (:meth:`set_parameters`); the server keeps every ``decimation``-th sample
(k mod decimation = 0: ≈ 1 kHz) and serves the parameters read-only, through
foxglove's parameter capability (a client's set request is answered with the values
unchanged) and the ``/live/parameters`` channel.

foxglove-sdk is imported on construction: :func:`require_foxglove` raises
:class:`MissingFoxglove` with the fix when it is not installed.
"""

from __future__ import annotations

import json
import threading
import time

import numpy as np

from .schemas import (CHANNELS, joint_state, learning_of, safety_of, schema_bytes, stamp,
                      timing_of)

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
LIVE_RATE_HZ = 1000.0  # the rate of the per-sample channels
INSTALL_HINT = "pip install .[live]"
SAMPLE_COLUMNS = ("k", "t_s", "y_m", "xd_m", "xd_dot_m_s", "u_v", "s", "fault")


class MissingFoxglove(RuntimeError):
    """foxglove-sdk is not importable."""


def require_foxglove():
    """The foxglove module, or MissingFoxglove naming the extra to install."""
    try:
        import foxglove
        import foxglove.websocket  # noqa: F401
    except ImportError as error:
        raise MissingFoxglove(f"the live view needs foxglove-sdk ({error}): {INSTALL_HINT}") \
            from None
    return foxglove


def decimation_for(period_s: float, rate_hz: float = LIVE_RATE_HZ) -> int:
    """Samples per live sample: the loop's rate over rate_hz, at least 1."""
    if not np.isfinite(period_s) or period_s <= 0:
        return 1
    return max(1, int(round(1.0 / (period_s * rate_hz))))


def _listener(server: "LiveServer"):
    """foxglove's ServerListener (the other callbacks: its defaults): the parameters,
    read-only."""
    from foxglove.websocket import ServerListener

    class Listener(ServerListener):
        def on_get_parameters(self, client, param_names, request_id=None):  # noqa: ARG002
            return server.foxglove_parameters(param_names)

        def on_set_parameters(self, client, parameters, request_id=None):  # noqa: ARG002
            return server.foxglove_parameters([p.name for p in parameters])

    return Listener()


class LiveServer:
    """The channels and the WebSocket server; ``port=0`` takes a free port."""

    def __init__(self, *, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 joint: str = "stage_x", decimation: int = 0, name: str = "pea_stage") -> None:
        self._fox = require_foxglove()
        from foxglove.websocket import Capability

        self.joint = joint
        self.decimation = decimation  # 0: from the samples' period
        self._epoch_ns: int | None = None
        self._parameters: dict[str, object] = {}
        self._node = ""
        self._limits: tuple[float, float] | None = None
        self._lock = threading.Lock()
        self.context = self._fox.Context()
        self.channels = {topic: self._fox.Channel(
            topic, schema=self._fox.Schema(name=schema["title"], encoding="jsonschema",
                                           data=schema_bytes(schema)),
            message_encoding="json", context=self.context)
            for topic, (schema, _) in CHANNELS.items()}
        self.server = self._fox.start_server(
            name=name, host=host, port=port, capabilities=[Capability.Parameters],
            server_listener=_listener(self), context=self.context)
        self.host = host
        self.published = 0  # live samples sent

    @property
    def port(self) -> int:
        return self.server.port

    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def _log(self, topic: str, message: dict, ns: int) -> None:
        channel = self.channels[topic]
        if channel.has_sinks():
            channel.log(message, log_time=ns)

    # -- samples ------------------------------------------------------------------
    def publish_samples(self, columns: dict[str, np.ndarray], *, now_ns: int | None = None,
                        epoch_ns: int | None = None) -> int:
        """Send every decimation-th of these records (fields of SAMPLE_COLUMNS, SI) on
        the per-sample channels; their stamps are t_s on an epoch fixed at the first
        batch: ``epoch_ns`` (the stamp of t_s = 0, when known), else the wall time
        then less the batch's last t_s. Returns how many."""
        k = np.asarray(columns["k"])
        if k.size == 0:
            return 0
        t = np.asarray(columns["t_s"])
        if self._epoch_ns is None:
            now = time.time_ns() if now_ns is None else now_ns
            self._epoch_ns = epoch_ns if epoch_ns is not None else now - int(round(t[-1] * 1e9))
            if not self.decimation:
                self.decimation = decimation_for(float(np.median(np.diff(t))) if t.size > 1
                                                 else float("nan"))
        chosen = np.nonzero(k.astype(np.int64) % self.decimation == 0)[0]
        rows = {name: np.asarray(columns[name])[chosen].tolist() for name in SAMPLE_COLUMNS}
        for i in range(chosen.size):
            self._publish_sample({name: rows[name][i] for name in SAMPLE_COLUMNS})
        self.published += chosen.size
        return int(chosen.size)

    def _publish_sample(self, r: dict) -> None:
        ns = self._epoch_ns + int(round(r["t_s"] * 1e9))
        self._log("/measured_state", joint_state(ns, self.joint, [r["y_m"]], [], [r["u_v"]]), ns)
        self._log("/controller_state", joint_state(ns, self.joint, [r["xd_m"]],
                                                   [r["xd_dot_m_s"]], [r["s"]]), ns)
        self._log("/live/error", {
            "timestamp": stamp(ns), "k": int(r["k"]), "t_s": r["t_s"], "position_m": r["y_m"],
            "reference_m": r["xd_m"], "error_m": r["y_m"] - r["xd_m"], "voltage_v": r["u_v"],
            "sliding": r["s"], "fault": int(r["fault"])}, ns)

    # -- diagnostics ----------------------------------------------------------------
    def publish_diagnostics(self, array: dict, ns: int | None = None) -> None:
        """A diagnostic_msgs/DiagnosticArray as a dict (header, status[level, name,
        message, hardware_id, values[key, value]]): mirrored, and its loop timing and
        safety state on their channels."""
        ns = time.time_ns() if ns is None else ns
        self._log("/diagnostics", array, ns)
        for status in array["status"]:
            timing = timing_of(status, ns)
            if timing is not None:
                self._log("/live/timing", timing, ns)
            learning = learning_of(status, ns)
            if learning is not None:
                self._log("/live/learning", learning, ns)
        safety = safety_of(array["status"], ns, self._limits)
        if safety is not None:
            self._log("/live/safety", safety, ns)

    # -- parameters -----------------------------------------------------------------
    def set_parameters(self, node: str, parameters: dict[str, object]) -> None:
        """The stage's parameters (name → value); sent to clients when they change."""
        with self._lock:
            changed = parameters != self._parameters or node != self._node
            self._parameters, self._node = dict(parameters), node
        low, high = parameters.get("u_min"), parameters.get("u_max")
        if isinstance(low, (int, float)) and isinstance(high, (int, float)):
            self._limits = (float(low), float(high))
        if not changed:
            return
        ns = time.time_ns()
        self._log("/live/parameters", {"timestamp": stamp(ns), "node": node,
                                       "parameters": parameters}, ns)
        self.server.publish_parameter_values(self.foxglove_parameters(None))

    def parameters(self) -> dict[str, object]:
        with self._lock:
            return dict(self._parameters)

    def foxglove_parameters(self, names: list[str] | None) -> list:
        values = self.parameters()
        chosen = values if not names else {n: values[n] for n in names if n in values}
        return [self._fox.Parameter(name, value=_native(value))
                for name, value in sorted(chosen.items())]

    def close(self) -> None:
        self.server.stop()


def _native(value):
    """A parameter value as foxglove takes it (lists of one kind; None → "")."""
    if value is None:
        return ""
    if isinstance(value, (list, tuple)):
        return [_native(v) for v in value]
    return value if isinstance(value, (bool, int, float, str)) else json.dumps(value)


__all__ = ["DEFAULT_HOST", "DEFAULT_PORT", "INSTALL_HINT", "LiveServer", "MissingFoxglove",
           "decimation_for", "require_foxglove"]
