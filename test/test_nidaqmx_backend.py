"""The NI-DAQmx backend (pea_stage/backends/nidaqmx_backend.py) through its port
interface with a fake device (no NI protocol can be emulated here), its calibration,
and the refusal without NI's driver (the real nidaqmx package)."""

import math
import sys
from collections import deque

import pytest

from pea_stage.backends import registry
from pea_stage.backends.errors import BackendError, BackendFault, BackendUnavailable
from pea_stage.backends.nidaqmx_backend import DaqOptions, NidaqmxBackend
from pea_stage.backends.nidaqmx_port import DaqPortError, DeviceInfo, NidaqmxPort
from pea_stage.backends.safety import SafetyLayer
from pea_stage.backends.safety_config import SafetyConfig
from pea_stage.core.errors import ParameterError


class FakeDaq:
    """A fake device behind the DaqPort protocol.

    AO volts → amplifier → a stage that moves ``um_per_input_v`` µm per amplifier-input
    volt (static) → a sensor module whose voltage follows the backend's calibration →
    AI (clipped to the AI range). Errors and warnings are queued by the test.
    """

    def __init__(self, *, um_per_input_v=5.0, ao_ranges=((-10.0, 10.0), (-5.0, 5.0)),
                 ai_ranges=((-10.0, 10.0),), max_rate_hz=250e3):
        self.um_per_input_v = um_per_input_v
        self.info = DeviceInfo("NI FakeDAQ (Dev1)", ao_ranges, ai_ranges, max_rate_hz)
        self.calls = []
        self.written = []
        self.ao = 0.0
        self.running = False
        self.opened = 0
        self.options = None
        self.open_error = None
        self.read_errors = deque()
        self.write_errors = deque()
        self.warnings = []

    def open(self, options):
        self.calls.append("open")
        if self.open_error is not None:
            raise self.open_error
        self.options = options
        self.opened += 1
        return self.info

    def start(self, u0):
        self.calls.append("start")
        self.running = True
        self.write(u0, 1.0)

    def read(self, timeout):
        self.calls.append("read")
        if not self.running:
            raise DaqPortError("task not running", -200474)
        if self.read_errors:
            raise DaqPortError("injected", self.read_errors.popleft())
        volts = self.options.sensor_volts(self.um_per_input_v * self.ao)
        lo, hi = self.options.ai_range_v
        return min(max(volts, lo), hi)

    def write(self, volts, timeout):
        self.calls.append("write")
        if not self.running:
            raise DaqPortError("task not running", -200474)
        if self.write_errors:
            raise DaqPortError("injected", self.write_errors.popleft())
        self.ao = volts
        self.written.append(volts)

    def take_warnings(self):
        codes, self.warnings = self.warnings, []
        return codes

    def stop(self):
        self.calls.append("stop")
        self.running = False

    def close(self):
        self.calls.append("close")
        self.running = False


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        self.t += 0.001
        return self.t


def make(**options):
    fake = FakeDaq()
    backend = NidaqmxBackend(options=DaqOptions(**options), port=fake, clock=Clock())
    return backend, fake


# -- calibration and options ------------------------------------------------------------
def test_calibration_maths():
    o = DaqOptions(amplifier_gain=10.0, piezo_limits_v=(-20.0, 120.0), ao_range_v=(-10, 10),
                   ai_range_v=(-10, 10), sensor_output_v=(0.0, 10.0), sensor_um_per_v=10.0,
                   sensor_offset_um=-5.0)
    assert o.u_limits == (-2.0, 10.0)  # the piezo's -20 V / gain, the AO's 10 V
    assert o.piezo_volts(10.0) == 100.0
    assert o.position_um(2.5) == 20.0 and o.sensor_volts(20.0) == 2.5
    assert o.sensor_span_v == (0.0, 10.0)
    assert o.position_range_um == (-5.0, 95.0)
    inverted = DaqOptions(sensor_um_per_v=-10.0, sensor_offset_um=100.0, sensor_output_v=(0, 10))
    assert inverted.position_range_um == (0.0, 100.0)
    assert DaqOptions(piezo_limits_v=None).u_limits == (-10.0, 10.0)
    assert DaqOptions().device == "Dev1" and DaqOptions().clock_source == "/Dev1/ai/SampleClock"
    assert DaqOptions(ao_clock_source="/Dev2/PFI0").clock_source == "/Dev2/PFI0"


@pytest.mark.parametrize("kw, match", [
    ({"rate_hz": 0}, r"rate_hz = 0 is invalid: allowed a finite rate in \(0, 1e6\] Hz"),
    ({"amplifier_gain": 0.0}, r"amplifier_gain = 0.0 .* \(0, 1000\] V/V"),
    ({"sensor_um_per_v": 0.0}, "sensor_um_per_v = 0.0 .* nonzero"),
    ({"ao_range_v": (5.0, -5.0)}, r"ao_range_v = \(5.0, -5.0\) .* low < high"),
    ({"ai_range_v": (0.0, 50.0)}, r"ai_range_v .* within ±10.5 V"),
    ({"ai_terminal": "single"}, "ai_terminal = 'single' .* one of default, rse, nrse, diff"),
    ({"ao_channel": "ao0"}, "ao_channel = 'ao0' .* 'Dev1/ao0'"),
    ({"piezo_limits_v": (200.0, 300.0)}, "piezo_limits_v .* overlaps ao_range_v"),
    ({"safe_voltage": -5.0}, r"safe_voltage = -5.0 .* within the chain's limits \[-2, 10\] V"),
    ({"timeout_s": 0.0}, r"timeout_s = 0.0 .* \[0.001, 10\] s"),
    ({"sensor_output_v": (10.2, 10.4), "ai_range_v": (-5.0, 5.0)}, "overlapping ai_range_v"),
])
def test_bad_options_say_expected_and_found(kw, match):
    with pytest.raises(ParameterError, match=match):
        DaqOptions(**kw)


def test_options_from_a_mapping():
    o = DaqOptions.from_mapping({"rate_hz": 2000, "ao_range_v": [-5, 5]})
    assert o.rate_hz == 2000.0 and o.ao_range_v == (-5.0, 5.0)
    with pytest.raises(ParameterError, match="rate = 1 is invalid: allowed a known option: "
                                             "ao_channel, ai_channel, rate_hz"):
        DaqOptions.from_mapping({"rate": 1})
    assert NidaqmxBackend(rate_hz=500.0, port=FakeDaq()).options.rate_hz == 500.0


# -- life cycle through the fake ------------------------------------------------------------
def test_configure_reports_limits_range_and_rate():
    backend, fake = make(rate_hz=2000.0, sensor_output_v=(0.0, 10.0))
    info = backend.configure()
    assert fake.calls == ["open"] and fake.options.rate_hz == 2000.0
    assert info.name == "nidaqmx" and info.max_rate_hz == 2000.0
    assert (info.u_min, info.u_max) == (-2.0, 10.0)
    assert (info.position_min, info.position_max) == (0.0, 100.0)
    assert not info.measures_velocity
    assert "NI FakeDAQ (Dev1)" in info.description and "hardware-timed single point" in \
        info.description
    assert backend.state == "inactive"


@pytest.mark.parametrize("um_per_v, offset", [(10.0, 0.0), (12.5, -3.0), (-10.0, 50.0)])
def test_activate_write_read_follow_the_calibration(um_per_v, offset):
    backend, fake = make(sensor_um_per_v=um_per_v, sensor_offset_um=offset, safe_voltage=1.0)
    backend.configure()
    with pytest.raises(BackendError, match="read\\(\\) needs the active state, found inactive"):
        backend.read()
    backend.activate()
    assert fake.calls[-2:] == ["start", "write"] and fake.written == [1.0]  # safe voltage
    for u in (0.0, 4.0, -1.5, 9.5):
        backend.write(u)
        m = backend.read()
        assert m.position == pytest.approx(5.0 * u, abs=1e-12)  # the fake stage's 5 µm/V
        assert math.isnan(m.velocity)
    assert fake.written == [1.0, 0.0, 4.0, -1.5, 9.5]
    assert backend.samples == 4 and backend.last_u == 9.5


def test_the_stamp_is_the_clock_at_the_read():
    backend, _ = make()
    backend.configure()
    backend.activate()
    a, b = backend.read().stamp, backend.read().stamp
    assert b - a == pytest.approx(0.001)


def test_writes_outside_the_limits_or_not_finite_are_refused_and_not_written():
    backend, fake = make()
    backend.configure()
    backend.activate()
    for u in (10.5, -2.5, math.nan, math.inf):
        with pytest.raises(BackendFault, match=r"refused u = .* within \[-2, 10\] V"):
            backend.write(u)
    assert fake.written == [0.0]


def test_late_loops_are_counted_not_raised():
    backend, fake = make()
    backend.configure()
    backend.activate()
    backend.write(2.0)
    fake.read_errors.append(-209800)
    assert backend.read().position == pytest.approx(10.0)  # the next sample
    fake.write_errors.append(-209801)
    backend.write(3.0)  # late: counted; the next period's write supersedes it
    fake.warnings += [209802, 200015]
    backend.write(3.0)
    fake.read_errors.append(-209803)
    backend.read()
    assert backend.late == 4
    assert dict(backend.late_by_code) == {-209800: 1, -209801: 1, 209802: 1, -209803: 1}
    assert dict(backend.warnings) == {200015: 1}
    assert backend.status()["late"] == 4 and backend.state == "active"
    fake.read_errors.extend([-209800, -209800])
    with pytest.raises(BackendFault, match="read late twice in a row") as caught:
        backend.read()
    assert caught.value.code == -209800 and caught.value.recoverable


def test_other_driver_errors_are_faults_with_the_code():
    backend, fake = make()
    backend.configure()
    backend.activate()
    fake.read_errors.append(-200279)
    with pytest.raises(BackendFault,
                       match=r"read failed: injected \(DAQmx code -200279\)") as caught:
        backend.read()
    assert caught.value.code == -200279 and caught.value.recoverable
    fake.write_errors.append(-200220)
    with pytest.raises(BackendFault) as caught:
        backend.write(1.0)
    assert not caught.value.recoverable
    assert not backend.on_error(caught.value)  # a bad device name: no reconnection helps


def test_deactivate_writes_the_safe_voltage_then_stops_and_reactivates():
    backend, fake = make(safe_voltage=0.5)
    backend.configure()
    backend.activate()
    backend.write(8.0)
    backend.deactivate()
    assert fake.written[-1] == 0.5 and fake.calls[-2:] == ["write", "stop"]
    assert backend.state == "inactive" and backend.last_u == 0.5
    backend.deactivate()  # idempotent
    assert fake.calls[-1] == "stop"
    backend.activate()
    assert backend.state == "active" and fake.written[-1] == 0.5


def test_on_error_reopens_the_tasks():
    backend, fake = make()
    backend.configure()
    backend.activate()
    assert backend.on_error(BackendFault("lost", code=-200279))
    assert fake.opened == 2 and backend.state == "inactive"
    assert fake.calls[-3:] == ["stop", "close", "open"]
    fake.open_error = DaqPortError("device gone", -200045)
    assert not backend.on_error(BackendFault("lost"))
    assert backend.state == "unconfigured"


def test_shutdown_is_safe_in_any_state_and_idempotent():
    backend, fake = make(safe_voltage=0.25)
    backend.shutdown()
    assert backend.state == "shut down"
    backend, fake = make(safe_voltage=0.25)
    backend.configure()
    backend.activate()
    backend.write(6.0)
    backend.shutdown()
    backend.shutdown()
    assert fake.written[-1] == 0.25 and fake.calls[-2:] == ["stop", "close"]
    with pytest.raises(BackendError, match="after shutdown"):
        backend.configure()


def test_the_device_must_support_the_ranges_and_the_rate():
    fake = FakeDaq(ao_ranges=((-5.0, 5.0),))
    backend = NidaqmxBackend(options=DaqOptions(), port=fake)
    with pytest.raises(BackendUnavailable, match=r"ao_range_v = \[-10, 10\] V is not within a "
                                                 r"range NI FakeDAQ \(Dev1\) supports: "
                                                 r"expected one of \[-5, 5\] V"):
        backend.configure()
    assert fake.calls == ["open", "close"] and backend.state == "unconfigured"
    backend = NidaqmxBackend(options=DaqOptions(rate_hz=500e3), port=FakeDaq())
    with pytest.raises(BackendUnavailable, match="rate_hz = 500000 Hz is above .* 250000 Hz"):
        backend.configure()
    fake = FakeDaq()
    fake.open_error = DaqPortError("Device identifier is invalid", -200220)
    with pytest.raises(BackendUnavailable, match="cannot set up Dev1/ao0 / Dev1/ai0 at 1000 Hz: "
                                                 "Device identifier is invalid \\(code -200220\\)"):
        NidaqmxBackend(port=fake).configure()


def test_behind_the_safety_layer_every_voltage_is_within_the_chain():
    backend, fake = make()
    info = backend.configure()
    safety = SafetyLayer(SafetyConfig(period=1e-3, u_min=-5.0, u_max=20.0, slew_rate=2000.0),
                         info)
    backend.activate()
    safety.activate(0.0)
    t = 0.0
    for k, u in enumerate([math.nan, 50.0, -50.0, math.inf] * 10):
        t += 1e-3
        safety.measurement(backend.read(), t)
        safety.command(u, t)
        backend.write(safety.output(t))
    assert min(fake.written) >= -2.0 and max(fake.written) <= 10.0
    steps = [abs(b - a) for a, b in zip(fake.written, fake.written[1:])]
    assert max(steps) <= 2.0 + 1e-12


# -- without the driver -----------------------------------------------------------------
def test_without_nis_driver_configure_refuses_naming_what_is_missing():
    import nidaqmx  # noqa: F401  (pinned in requirements.txt: the real package, no driver)

    backend = NidaqmxBackend()  # the real port
    with pytest.raises(BackendUnavailable, match=r"NI-DAQmx \(NI's driver\) is not installed: "
                                                 r"the nidaqmx package imports, but its first "
                                                 r"Task\(\) raised DaqNotFoundError"):
        backend.configure()
    assert backend.state == "unconfigured"
    backend.shutdown()
    with pytest.raises(BackendUnavailable, match="DaqNotFoundError"):
        registry.create("nidaqmx", rate_hz=1000.0).configure()


def test_without_the_nidaqmx_package_configure_names_the_pip_pin(monkeypatch):
    monkeypatch.setitem(sys.modules, "nidaqmx", None)  # import nidaqmx → ImportError
    with pytest.raises(BackendUnavailable, match=r"the Python package nidaqmx is not installed "
                                                 r".* pip install nidaqmx==1.7.0"):
        NidaqmxBackend(port=NidaqmxPort()).configure()


# -- the real port's calls, against a stand-in of the nidaqmx API ------------------------------
class StandIn:
    """Task, Device and the stream reader/writer of nidaqmx replaced by recorders; the
    package's own constants, DaqError and DaqWarning are the real ones. This checks the
    calls the real port makes, not what NI's driver does with them."""

    def __init__(self):
        import nidaqmx.errors

        self.errors = nidaqmx.errors
        self.log = []
        self.reads = deque()  # floats, or ("error", code), or ("warning", code, value)
        stand_in = self

        class Channels:
            def __init__(self, task):
                self.task = task

            def add_ai_voltage_chan(self, channel, **kw):
                stand_in.log.append((self.task.name, "add_ai_voltage_chan", channel, kw))

            def add_ao_voltage_chan(self, channel, **kw):
                stand_in.log.append((self.task.name, "add_ao_voltage_chan", channel, kw))

        class Timing:
            def __init__(self, task):
                self.task = task
                self.samp_clk_max_rate = 500e3 if task.name.endswith("ai") else 800e3

            def cfg_samp_clk_timing(self, rate, **kw):
                stand_in.log.append((self.task.name, "cfg_samp_clk_timing", rate, kw))

        class Task:
            def __init__(self, name=""):
                self.name = name
                self.ai_channels = self.ao_channels = Channels(self)
                self.timing = Timing(self)
                self.in_stream = self.out_stream = self
                stand_in.log.append((name, "Task"))

            def start(self):
                stand_in.log.append((self.name, "start"))

            def stop(self):
                stand_in.log.append((self.name, "stop"))

            def close(self):
                stand_in.log.append((self.name, "close"))

        class Reader:
            def __init__(self, stream):
                self.task = stream

            def read_one_sample(self, timeout=10):
                item = stand_in.reads.popleft()
                if isinstance(item, tuple) and item[0] == "error":
                    raise stand_in.errors.DaqError("late or broken", item[1])
                if isinstance(item, tuple):
                    import warnings
                    warnings.warn(stand_in.errors.DaqWarning("a warning", item[1]))
                    return item[2]
                return item

        class Writer:
            def __init__(self, stream, auto_start=None):
                self.task, self.auto_start = stream, auto_start

            def write_one_sample(self, data, timeout=10):
                stand_in.log.append((self.task.name, "write_one_sample", data, self.auto_start))

        class Device:
            product_type = "PCIe-6361"
            ao_voltage_rngs = [-10.0, 10.0, -5.0, 5.0]
            ai_voltage_rngs = [-10.0, 10.0, -1.0, 1.0]

            def __init__(self, name):
                self.name = name

        self.Task, self.Reader, self.Writer, self.Device = Task, Reader, Writer, Device


@pytest.fixture
def stand_in(monkeypatch):
    import nidaqmx
    import nidaqmx.stream_readers
    import nidaqmx.stream_writers
    import nidaqmx.system

    fake = StandIn()
    monkeypatch.setattr(nidaqmx, "Task", fake.Task)
    monkeypatch.setattr(nidaqmx.system, "Device", fake.Device)
    monkeypatch.setattr(nidaqmx.stream_readers, "AnalogSingleChannelReader", fake.Reader)
    monkeypatch.setattr(nidaqmx.stream_writers, "AnalogSingleChannelWriter", fake.Writer)
    return fake


def test_the_real_port_sets_up_hardware_timed_single_point_on_one_clock(stand_in):
    from nidaqmx.constants import AcquisitionType, TerminalConfiguration

    backend = NidaqmxBackend(options=DaqOptions(rate_hz=2000.0, ai_terminal="diff",
                                                ai_range_v=(-1.0, 1.0), safe_voltage=0.5))
    info = backend.configure()
    hwtsp = AcquisitionType.HW_TIMED_SINGLE_POINT
    assert stand_in.log == [
        ("pea_stage_ai", "Task"), ("pea_stage_ao", "Task"),
        ("pea_stage_ai", "add_ai_voltage_chan", "Dev1/ai0",
         {"terminal_config": TerminalConfiguration.DIFF, "min_val": -1.0, "max_val": 1.0}),
        ("pea_stage_ao", "add_ao_voltage_chan", "Dev1/ao0", {"min_val": -10.0, "max_val": 10.0}),
        ("pea_stage_ai", "cfg_samp_clk_timing", 2000.0, {"sample_mode": hwtsp}),
        ("pea_stage_ao", "cfg_samp_clk_timing", 2000.0,
         {"source": "/Dev1/ai/SampleClock", "sample_mode": hwtsp}),
    ]
    assert info.description.startswith("NI PCIe-6361 (Dev1): Dev1/ao0")
    del stand_in.log[:]
    backend.activate()
    assert stand_in.log == [("pea_stage_ao", "start"), ("pea_stage_ai", "start"),
                            ("pea_stage_ao", "write_one_sample", 0.5, False)]
    stand_in.reads.extend([0.25, ("warning", 209802, 0.5), ("error", -209800), 0.75,
                           ("error", -200279)])
    assert backend.read().position == 2.5
    assert backend.read().position == 5.0 and backend.late_by_code == {209802: 1}
    assert backend.read().position == 7.5 and backend.late_by_code[-209800] == 1
    with pytest.raises(BackendFault, match="DAQmx code -200279") as caught:
        backend.read()
    assert caught.value.code == -200279
    del stand_in.log[:]
    backend.shutdown()
    assert stand_in.log == [("pea_stage_ao", "write_one_sample", 0.5, False),
                            ("pea_stage_ai", "stop"), ("pea_stage_ao", "stop"),
                            ("pea_stage_ai", "close"), ("pea_stage_ao", "close")]


def test_the_real_port_checks_the_devices_ranges(stand_in):
    backend = NidaqmxBackend(options=DaqOptions(ai_range_v=(-2.0, 2.0)))
    backend.configure()  # within [-10, 10]
    backend.shutdown()
    backend = NidaqmxBackend(options=DaqOptions(rate_hz=600e3))
    with pytest.raises(BackendUnavailable, match="above NI PCIe-6361 \\(Dev1\\)'s highest sample "
                                                 "clock for these tasks, 500000 Hz"):
        backend.configure()
    assert stand_in.log[-2:] == [("pea_stage_ai", "close"), ("pea_stage_ao", "close")]


def test_the_real_port_goes_on_when_the_device_does_not_say_its_ranges(stand_in, monkeypatch):
    def refuse(self):
        raise stand_in.errors.DaqError("property not supported", -200197)

    monkeypatch.setattr(stand_in.Device, "ao_voltage_rngs", property(refuse))
    backend = NidaqmxBackend(options=DaqOptions())
    assert backend.configure().u_max == 10.0
    assert backend.device.ao_ranges == () and backend.device.ai_ranges == ((-10.0, 10.0),
                                                                           (-1.0, 1.0))
