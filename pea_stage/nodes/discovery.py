"""DDS discovery on a hardware backend: this host only, unless the user chose.

A plant that drives a real stage must not be discoverable (and commandable) from
every host on the network. ROS 2 bounds discovery with the environment variable
``ROS_AUTOMATIC_DISCOVERY_RANGE`` (LOCALHOST, SUBNET, OFF, SYSTEM_DEFAULT), which
rcl reads in ``rclpy.init``: it has to be in the environment before that call. The
backend, though, is a parameter, which the node reads after it. So
:func:`limit_for_hardware` reads the backend from the command line before
``rclpy.init`` (the ``--ros-args`` ``-p``/``--param`` rules and ``--params-file``
files, for the node's name and namespace after ``__node``/``__ns`` remaps) and, when
any of them names a backend other than ``sim`` for this node and the variable is not
set, sets it to LOCALHOST. A value the user set is kept (SUBNET on purpose: a plant
commanded from another host); the node logs either. The check is deliberately
over-inclusive: any candidate value counts, whichever rule would win, so a sim plant
whose file names pi_gcs and whose command line overrides it also stays on this host.
After init the plant checks the backend it really got (:func:`unlimited_hardware`)
and refuses to start if the range was still not set, so a backend set in a way this
parser does not see (none known) stops the node rather than run discoverable.

Announcements (:func:`prompt_announcements`, every node's ``run_node`` before
``rclpy.init``), opt-in with ``PEA_STAGE_PROMPT_ANNOUNCEMENTS=1`` (``OPT_IN_VAR``):
Fast DDS announces a participant every 3 s by default, and a new participant (``ros2
node list --no-daemon``, a recorder, a viewer) often learned of a running node only
from that periodic announcement: later than 2 s after its own node was created (up to
3.2 s) in 4 of 20 tries with the lockstep loop running and 6 of 20 with it idle
(docs/ros_interface.md, "Discovery by a new participant"). Opted in, and unless the
user chose a Fast DDS profile, the nodes get one that announces every ``ANNOUNCE_S``
(a datagram of about half a kilobyte per node and period); the lease (20 s) is Fast
DDS' default.

No ROS imports: it runs before rclpy.init.
"""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path
from typing import NamedTuple

import yaml

RANGE_VAR = "ROS_AUTOMATIC_DISCOVERY_RANGE"
LIMITED = "LOCALHOST"
SIMULATED = ("sim",)
# --ros-args flags that take a value (the ones read here and the rest, to skip it)
_VALUED = {"-p", "--param", "-r", "--remap", "--params-file", "--log-level",
           "--log-config-file", "-e", "--enclave", "--log-file-name"}


class Decision(NamedTuple):
    """What :func:`limit_for_hardware` found and did."""

    node: str                # the node's fully qualified name it resolved
    backends: tuple          # every value of ``backend`` given for that node, in order
    hardware: bool           # one of them is not a simulated backend
    value: str               # the variable's value now ("" if unset)
    set_here: bool           # True if limit_for_hardware set it
    problem: str = ""        # a params file it could not read (counted as hardware)

    def line(self) -> tuple[str, str]:
        """(level, text) for the node's log."""
        if self.set_here:
            why = self.problem or f"backend {', '.join(self.backends)}"
            return "info", (f"DDS discovery limited to this host: {RANGE_VAR}={LIMITED} "
                            f"set before rclpy.init ({why}; set {RANGE_VAR} yourself "
                            "to choose another range)")
        if self.value.upper() == LIMITED:
            return "info", f"DDS discovery limited to this host: {RANGE_VAR}={self.value}"
        return "warning", (f"DDS discovery not limited to this host: {RANGE_VAR}="
                           f"{self.value} from the environment, on a hardware backend")


def ros_arguments(argv) -> list[str]:
    """The tokens inside ``--ros-args`` ... (``--`` or the end), every such block."""
    out, inside = [], False
    for token in list(argv)[1:]:
        if token == "--ros-args":
            inside = True
        elif inside and token == "--":
            inside = False
        elif inside:
            out.append(token)
    return out


def _rules(ros_args: list[str]) -> list[tuple[str, str]]:
    """(flag, value) for every valued flag, in order."""
    rules, k = [], 0
    while k < len(ros_args):
        flag = ros_args[k]
        if flag in _VALUED and k + 1 < len(ros_args):
            rules.append((flag, ros_args[k + 1]))
            k += 2
        else:
            k += 1
    return rules


def _name_pattern(key: str) -> re.Pattern:
    """A parameter-file node key (``plant``, ``/ns/plant``, ``/**/plant``, ``/*/plant``,
    ``/**``) as a pattern on fully qualified names."""
    parts = [p for p in key.strip("/").split("/") if p]
    regex = "".join("(/[^/]+)*" if p == "**" else "/[^/]+" if p == "*"
                    else "/" + re.escape(p) for p in parts)
    return re.compile(f"^{regex}$")


def _matches(key: str, fqn: str) -> bool:
    return bool(_name_pattern(key).match(fqn))


def resolve_node(ros_args: list[str], name: str, namespace: str = "/") -> str:
    """The node's fully qualified name after the ``__node`` / ``__ns`` remaps."""
    for flag, rule in _rules(ros_args):
        if flag not in ("-r", "--remap") or ":=" not in rule:
            continue
        lhs, value = rule.split(":=", 1)
        prefix, _, target = lhs.rpartition(":")
        if prefix and prefix != name:
            continue
        if target in ("__node", "__name"):
            name = value
        elif target == "__ns":
            namespace = value if value.startswith("/") else "/" + value
    return namespace.rstrip("/") + "/" + name


def _file_values(path: str, fqn: str, param: str) -> list:
    with open(path) as handle:
        data = yaml.safe_load(handle) or {}
    found = []

    def walk(tree: dict, prefix: str) -> None:
        for key, value in tree.items():
            if not isinstance(value, dict):
                continue
            key = str(key)
            full = key if key.startswith("/") else f"{prefix}/{key}"
            if "ros__parameters" in value:
                params = value["ros__parameters"] or {}
                if _matches(full, fqn) and param in params:
                    found.append(params[param])
            else:
                walk(value, full.rstrip("/"))
    if isinstance(data, dict):
        walk(data, "")
    return found


def parameter_values(ros_args: list[str], fqn: str, param: str) -> tuple[list, str]:
    """Every value of ``param`` the command line gives node ``fqn``, in order, and the
    first params file that could not be read ("" if none)."""
    values, problem = [], ""
    basename = fqn.rsplit("/", 1)[1]
    for flag, rule in _rules(ros_args):
        if flag in ("-p", "--param") and ":=" in rule:
            lhs, text = rule.split(":=", 1)
            prefix, _, target = lhs.rpartition(":")
            if target == param and (not prefix or prefix == basename
                                    or _matches(prefix, fqn)):
                try:
                    values.append(yaml.safe_load(text))
                except yaml.YAMLError:
                    values.append(text)
        elif flag == "--params-file":
            try:
                values.extend(_file_values(rule, fqn, param))
            except (OSError, yaml.YAMLError) as error:
                problem = problem or f"params file {rule} unreadable here: {error}"
    return values, problem


def limit_for_hardware(argv, name: str, *, param: str = "backend", default: str = "sim",
                       environ=None) -> Decision:
    """Before rclpy.init: set ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` in
    ``environ`` (default os.environ) if the command line gives node ``name`` a
    non-simulated ``param`` (or a params file cannot be read) and the variable is not
    set (or empty)."""
    environ = os.environ if environ is None else environ
    ros_args = ros_arguments(argv)
    fqn = resolve_node(ros_args, name)
    values, problem = parameter_values(ros_args, fqn, param)
    backends = tuple(str(v) for v in values) or (default,)
    hardware = bool(problem) or any(b not in SIMULATED for b in backends)
    value = environ.get(RANGE_VAR, "")
    set_here = hardware and not value
    if set_here:
        environ[RANGE_VAR] = value = LIMITED
    return Decision(fqn, backends, hardware, value, set_here, problem)


def current(node: str, backend: str, environ=None) -> Decision:
    """The decision as the environment has it (a node not started by its main())."""
    environ = os.environ if environ is None else environ
    return Decision(node, (backend,), backend not in SIMULATED,
                    environ.get(RANGE_VAR, ""), False)


def unlimited_hardware(backend: str, environ=None) -> str:
    """After init, on the backend the node really got: the reason to refuse to start
    ("" if fine): a hardware backend with the range still unset."""
    environ = os.environ if environ is None else environ
    if backend in SIMULATED or environ.get(RANGE_VAR, ""):
        return ""
    return (f"{RANGE_VAR} set before rclpy.init (LOCALHOST: this host only; SUBNET: "
            "other hosts may command it); the command line did not show this backend "
            "before init")


PROFILES_VAR = "FASTDDS_DEFAULT_PROFILES_FILE"
# what else chooses a Fast DDS profile: the old variable, a file in the working directory
_CHOSEN = (PROFILES_VAR, "FASTRTPS_DEFAULT_PROFILES_FILE")
_CWD_PROFILES = "DEFAULT_FASTDDS_PROFILES.xml"
_FASTDDS_RMW = ("", "rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp")
ANNOUNCE_S = 0.25  # s between two announcements of a participant (Fast DDS: 3 s)
# Opt-in (=1), off by default: Fast DDS 3.2.2 (the wheels') can deadlock a participant when
# its announcement timer fires while a receive thread removes a remote endpoint (the event
# thread waits for the PDP mutex, the receive thread holds it and waits for the event
# thread: gdb on a hung node). With announcements every 0.25 s (the timer firing 12 times
# as often): 2 node hangs in 388 runs of a 3-node experiment beside a CPU hog, and one
# failed CI run in 9; the rate without them was not measured (docs/ros_interface.md,
# "Discovery by a new participant").
OPT_IN_VAR = "PEA_STAGE_PROMPT_ANNOUNCEMENTS"
ANNOUNCE_PROFILE = f"""<?xml version="1.0" encoding="UTF-8" ?>
<!-- pea_stage: participants announce every {ANNOUNCE_S:g} s, so that a new participant
     sees the nodes within one period (pea_stage/nodes/discovery.py) -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="pea_stage_prompt_announcements" is_default_profile="true">
    <rtps><builtin><discovery_config>
      <leaseAnnouncement><sec>0</sec><nanosec>{round(ANNOUNCE_S * 1e9)}</nanosec></leaseAnnouncement>
    </discovery_config></builtin></rtps>
  </participant>
</profiles>
"""


def prompt_announcements(environ=None, directory=None) -> str:
    """Before rclpy.init: point ``FASTDDS_DEFAULT_PROFILES_FILE`` at a profile that
    announces the participant every ``ANNOUNCE_S`` (written to ``directory``, default
    the temp directory, once per user); the path, or "" when left alone: a profile
    the user chose (either variable, or ``DEFAULT_FASTDDS_PROFILES.xml`` in the working
    directory), or an RMW other than Fast DDS."""
    environ = os.environ if environ is None else environ
    if environ.get(OPT_IN_VAR, "") != "1":
        return ""  # off by default: see OPT_IN_VAR
    if any(environ.get(var) for var in _CHOSEN) or Path(_CWD_PROFILES).exists():
        return ""
    if environ.get("RMW_IMPLEMENTATION", "") not in _FASTDDS_RMW:
        return ""
    folder = Path(directory or tempfile.gettempdir())
    path = folder / f"pea_stage_fastdds_{os.getuid()}.xml"
    try:
        if not path.is_file() or path.read_text() != ANNOUNCE_PROFILE:
            handle, temporary = tempfile.mkstemp(dir=folder, suffix=".xml")
            with os.fdopen(handle, "w") as out:
                out.write(ANNOUNCE_PROFILE)
            os.replace(temporary, path)
    except OSError:
        return ""  # no profile: Fast DDS' defaults (slower discovery, nothing worse)
    environ[PROFILES_VAR] = str(path)
    return str(path)
