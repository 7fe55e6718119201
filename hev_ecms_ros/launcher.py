"""Start the node graph as separate processes (the `hev-ecms launch` engine).

Without ros2cli/launch (the PyPI wheels) this does what ``ros2 launch`` would: each node is its
own process, started as

1. ``ros2 run hev_ecms_ros <node>`` when ``ros2`` is on PATH, else
2. ``<prefix>/lib/hev_ecms_ros/<node>`` for the first prefix in AMENT_PREFIX_PATH whose ament
   index lists hev_ecms_ros (how ``ros2 run`` resolves it; a ``colcon build`` install), else
3. the console script next to the Python interpreter (``pip install``), else
4. ``python -m hev_ecms_ros.nodes.<node>``.

The environment gets AMENT_PREFIX_PATH (the interpreter prefix added: the wheels' ament index
lives there), FASTRTPS_DEFAULT_PROFILES_FILE = config/fastdds_discovery.xml (longer initial
participant announcements: the graph's processes start over 1-3 s; with Fast DDS and no
profile of the user's), a ROS_DOMAIN_ID (unless set: one leased for the run and verified free of DDS
participants, ``hev_ecms_ros.domain``, so two graphs on this machine never share a domain) and
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless the user set them. A domain the user set is
refused when another graph's participants are on it (in the root namespace; a graph in its own
namespace may share a domain, and the replay's node-list check refuses a second graph in the
same namespace).

Before any process starts, the bag is checked (``bag.replay_input``: a missing GNSS topic or
fixes too far apart to bridge are refused) and every config file is loaded: bad input is
one error line, exit code 2, nothing started. Then every node starts at once, with the start-up
handshake of :mod:`hev_ecms_ros.graph` (each publisher -> consumer pair matched before the
replay plays), ``--namespace`` (``-r __ns:=/NS`` and ``/clock`` remapped into it), a params
file and ROS arguments passed through to every node. The launcher waits for the replay; a node
that exits before it ends the run at once (its last error lines and log are reported), and
``run_timeout_s`` bounds the whole run. Every process is stopped in order (replay, processing
nodes, recorder last so that it drains everything): SIGINT, after ``sigint_timeout_s`` a stack
dump (SIGUSR1) and SIGTERM, after ``term_timeout_s`` SIGKILL; which node needed which is
reported. :attr:`LaunchResult.ok` is true only when every process exited 0 and nothing failed.

``foxglove_port`` also starts the Foxglove bridge (hev_ecms_ros.nodes.foxglove_bridge), a
consumer of every topic in the handshake (each node waits for it to match), stopped with the
recorder. ``nodes`` starts only some nodes of the graph (the others run on another host, README
"The graph on two machines"); the handshake still covers the whole graph, wherever each node
runs, and the domain is then not required to be free (the rest of the graph is on it). A
launch without the replay runs until SIGINT (or ``run_timeout_s``).
"""

from __future__ import annotations

import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from hev_ecms_ros import graph
from hev_ecms_ros.ament import add_ament_prefix
from hev_ecms_ros.domain import (
    DomainLease,
    check_domain_free,
    lease_domain,
    participants_on_domain,
    try_lease,
)

PACKAGE = "hev_ecms_ros"
PROCESSING_NODES = graph.PROCESSING_NODES
ALL_NODES = (graph.REPLAY, *PROCESSING_NODES, graph.RECORDER)
# The Foxglove WebSocket bridge (hev_ecms_ros.nodes.foxglove_bridge): only with foxglove_port.
BRIDGE_NODE = graph.BRIDGE
# Wall time between "every node ready" and the replay's first sample (its start_delay_s). None:
# every publisher -> consumer pair of the graph is in the handshake, matched on both sides
# (each node checks its publishers' and its subscriptions' counts before it reports ready), so
# a reliable writer holds each first sample for a reader it has matched. (It was 0.5 s, "for
# discovery to settle", from before the handshake covered every pair.)
READY_SETTLE_S = 0.0
# Wall time a node gets to exit after SIGINT before SIGTERM: a node's own bounded clean-up
# (nodes/runtime.py: executor shutdown 0.5 s + destroy_node 2 s) plus its reaction to the signal,
# which took over 5 s on a starved 2-core machine (a fresh clone's CI run, cold caches).
SIGINT_TIMEOUT_S = 10.0
# With a shared domain (a namespace on a domain that has participants), the replay watches the
# node list this long before it plays: DDS discovery shows an existing node within ~3.1 s.
SHARED_DOMAIN_SETTLE_S = 3.5
# Fast DDS discovery timing of the graph (config/fastdds_discovery.xml, see graph_env), given
# to Fast DDS through its standard profiles variable (Fast DDS 2.x: Jazzy's); the RMWs that read it.
DISCOVERY_PROFILE = "fastdds_discovery.xml"
FASTDDS_PROFILES_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"
FASTDDS_RMWS = ("", "rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp")
# Exit codes of ``hev-ecms launch``
EXIT_OK = 0
EXIT_FAILED = 1
EXIT_REFUSED = 2
NAMESPACE_RE = re.compile(r"^/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*$")


def graph_env(
    base: Mapping[str, str] | None = None, domain_id: int | None = None
) -> dict[str, str]:
    """The environment of the graph's processes (see module docstring).

    ROS_DOMAIN_ID: ``domain_id`` if given, else the user's; left unset otherwise (the caller
    leases one, :func:`launch` does).
    """
    env = dict(os.environ if base is None else base)
    add_ament_prefix(env)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(int(domain_id))
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("PYTHONUNBUFFERED", "1")
    profile = discovery_profile(env)
    if profile is not None:
        env[FASTDDS_PROFILES_ENV] = str(profile)
    return env


def discovery_profile(env: Mapping[str, str]) -> Path | None:
    """config/fastdds_discovery.xml (Fast DDS discovery timing of the graph, reasons in the
    file), for an environment that uses Fast DDS and has no XML profile of its own; else None.
    Looked for in HEV_ECMS_CONFIG_DIR, then next to the package's config."""
    if env.get("RMW_IMPLEMENTATION", "") not in FASTDDS_RMWS:
        return None
    if env.get(FASTDDS_PROFILES_ENV) or env.get("FASTDDS_DEFAULT_PROFILES_FILE"):
        return None  # the user's own profile
    dirs = [Path(env["HEV_ECMS_CONFIG_DIR"])] if env.get("HEV_ECMS_CONFIG_DIR") else []
    dirs.append(Path(__file__).resolve().parents[1] / "config")  # the source tree
    for prefix in (sys.prefix, *env.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        if prefix:
            dirs.append(Path(prefix) / "share" / PACKAGE / "config")
    return next((d / DISCOVERY_PROFILE for d in dirs if (d / DISCOVERY_PROFILE).is_file()), None)


def resolve_executable(node: str, env: Mapping[str, str] | None = None) -> list[str]:
    """The command that starts ``node`` (see module docstring for the order)."""
    e = dict(os.environ if env is None else env)
    if node not in (*ALL_NODES, BRIDGE_NODE):
        raise ValueError(f"unknown node {node!r}; nodes: {', '.join(ALL_NODES)}")
    ros2 = shutil.which("ros2", path=e.get("PATH"))
    if ros2:
        return [ros2, "run", PACKAGE, node]
    for prefix in e.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if not prefix:
            continue
        marker = Path(prefix) / "share" / "ament_index" / "resource_index" / "packages" / PACKAGE
        exe = Path(prefix) / "lib" / PACKAGE / node
        if marker.is_file() and exe.is_file() and os.access(exe, os.X_OK):
            return [str(exe)]
    script = Path(sys.executable).parent / node
    if script.is_file() and os.access(script, os.X_OK):
        return [str(script)]
    found = shutil.which(node, path=e.get("PATH"))
    if found:
        return [found]
    return [sys.executable, "-m", f"{PACKAGE}.nodes.entry", node]


@dataclass
class ManagedProcess:
    name: str
    argv: list[str]
    popen: subprocess.Popen[bytes]
    log_path: Path

    def alive(self) -> bool:
        return self.popen.poll() is None


@dataclass
class LaunchResult:
    bag: Path
    recording: Path | None
    replay_returncode: int | None
    returncodes: dict[str, int | None] = field(default_factory=dict)
    log_dir: Path = Path()
    domain_id: int = 0
    wall_time_s: float = 0.0
    namespace: str = ""
    failure: str | None = None  # why the run failed (None: it did not)
    failed_node: str | None = None  # the node whose log explains it
    detect_s: float | None = None  # wall time from the start to the failure's detection
    detect_epoch_s: float | None = (
        None  # time.time() at the detection (to compare across processes)
    )
    escalations: dict[str, str] = field(default_factory=dict)  # node -> SIGTERM / SIGKILL
    nodes: tuple[str, ...] = ALL_NODES  # the graph's nodes this launch started (``nodes=``)

    @property
    def ok(self) -> bool:
        replay_ok = self.replay_returncode == 0 or graph.REPLAY not in self.nodes
        return self.failure is None and replay_ok and all(c == 0 for c in self.returncodes.values())

    def log(self, node: str) -> Path:
        return self.log_dir / f"{node}.log"


# Lines of a node's traceback shown by :func:`last_error_lines` (its header included).
TRACEBACK_LINES = 16


def last_error_lines(log: Path, n: int = 6) -> list[str]:
    """The last ``n`` error/warning lines of a node log (else its last ``n`` lines); with a
    Python traceback after them, that traceback's frame lines and exception line instead
    (at most ``TRACEBACK_LINES``: where it was raised is what the reader needs)."""
    try:
        lines = log.read_text(errors="replace").splitlines()
    except OSError:
        return []
    marked = [ln for ln in lines if re.search(r"ERROR|FATAL|Traceback|Error:|\[WARN\]", ln)]
    starts = [i for i, ln in enumerate(lines) if ln.startswith("Traceback (most recent call")]
    if starts and n > 1:
        block = [lines[starts[-1]]]
        for ln in lines[starts[-1] + 1 :]:
            if not ln.startswith(" "):  # the exception line ends the block
                block.append(ln)
                break
            if ln.strip().strip("^~ "):  # not a caret marker line
                block.append(ln)
        return block[:1] + block[1:][-(TRACEBACK_LINES - 1) :]
    return (marked or lines)[-n:]


# faulthandler's dump (SIGUSR1 before the launcher's SIGTERM, or a node's own clean-up bound):
# one header per thread, then its frames, innermost first
_DUMP_HEADER = re.compile(r"^(Current thread|Thread) (0x[0-9a-fA-F]+) \(most recent call first\):$")
_DUMP_FRAME = re.compile(r'^  File "(.*)", line (\d+) in (.+)$')


def stack_dump_lines(log: Path, frames: int = 3) -> list[str]:
    """The last stack dump in a node log, one line per thread: its innermost ``frames`` frames
    as ``function (file:line)``, innermost first; "(current)" marks the thread the dump ran on
    (a SIGUSR1 dump: the main thread, which took the signal). Empty when the log holds no
    dump."""
    try:
        lines = log.read_text(errors="replace").splitlines()
    except OSError:
        return []
    heads = [i for i, ln in enumerate(lines) if _DUMP_HEADER.match(ln)]
    if not heads:
        return []
    start = heads[-1]  # back over the dump's own lines to its first thread
    while start > 0 and (
        _DUMP_HEADER.match(lines[start - 1])
        or _DUMP_FRAME.match(lines[start - 1])
        or not lines[start - 1].strip()
    ):
        start -= 1
    out: list[str] = []
    thread: list[str] = []
    label = ""
    for ln in [*lines[start:], ""]:
        head = _DUMP_HEADER.match(ln)
        frame = _DUMP_FRAME.match(ln)
        if frame is not None:
            path, line, func = frame.groups()
            thread.append(f"{func} ({Path(path).name}:{line})")
            continue
        if label:
            out.append(f"{label}: {' < '.join(thread[:frames]) or '(no Python frame)'}")
            label, thread = "", []
        if head is not None:
            current = " (current)" if head.group(1) == "Current thread" else ""
            label = f"thread {head.group(2)}{current}"
        elif ln.strip():
            break  # the dump ended
    return out


def start_process(
    name: str, argv: Sequence[str], env: Mapping[str, str], log_dir: Path
) -> ManagedProcess:
    log_path = log_dir / f"{name}.log"
    fh = log_path.open("wb")
    try:
        popen = subprocess.Popen(
            list(argv),
            env=dict(env),
            stdout=fh,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
        )
    finally:
        fh.close()
    return ManagedProcess(name, list(argv), popen, log_path)


def stop_processes(
    procs: Sequence[ManagedProcess],
    sigint_timeout_s: float = SIGINT_TIMEOUT_S,
    term_timeout_s: float = 5.0,
    escalations: dict[str, str] | None = None,
) -> dict[str, int | None]:
    """SIGINT every process, wait; ask the ones left for a stack dump (SIGUSR1, into their log)
    and SIGTERM them, wait; SIGKILL the rest. ``escalations`` gets node -> the signal that was
    needed beyond SIGINT."""
    esc = {} if escalations is None else escalations
    stages = ((signal.SIGINT, sigint_timeout_s), (signal.SIGTERM, term_timeout_s))
    for sig, timeout in stages:
        left = [p for p in procs if p.alive()]
        for p in left:
            if sig == signal.SIGTERM:
                esc[p.name] = "SIGTERM"
                _signal(p, signal.SIGUSR1)
                time.sleep(0.2)  # the dump is written by a C thread at once
            _signal(p, sig)
        deadline = time.monotonic() + timeout
        for p in left:
            try:
                p.popen.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
    for p in procs:
        if p.alive():
            esc[p.name] = "SIGKILL"
            p.popen.kill()
            p.popen.wait()
    return {p.name: p.popen.returncode for p in procs}


def _signal(p: ManagedProcess, sig: int) -> None:
    try:
        p.popen.send_signal(sig)
    except ProcessLookupError:
        pass


def default_bag(scenario: int, road: str = "flat") -> Path:
    """bags/scenario<N> (flat) or bags/scenario<N>_closed of the source tree or the installed
    share dir, else a fresh one."""
    from hev_ecms_ros.bag.gnss import scenario_bag_name
    from hev_ecms_ros.core.config import config_dir

    name = scenario_bag_name(scenario, road)
    candidate = config_dir().parent / "bags" / name
    if (candidate / "metadata.yaml").is_file():
        return candidate
    from hev_ecms_ros.bag.gnss import bag_cycle, write_gnss_bag

    tmp = Path(tempfile.mkdtemp(prefix="hev_ecms_bag_"))
    return write_gnss_bag(bag_cycle(name), tmp / name)


def _fresh_dir(base: Path, stem: str) -> Path:
    base.mkdir(parents=True, exist_ok=True)
    k = 0
    while (base / f"{stem}_{k}").exists():
        k += 1
    return base / f"{stem}_{k}"


def restore_sigint() -> None:
    """Give this process Python's SIGINT handler if it inherited SIGINT as ignored (a
    background job of a non-interactive shell): the nodes it starts then get SIGINT at its
    default from exec on, instead of inheriting the ignore. Only from the main thread (Python
    sets handlers there only; the nodes install their own SIGINT handler anyway, entry.py):
    a launch() from another thread (a test fixture, in a suite run as a background job) raised
    "signal only works in main thread"."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def check_inputs(bag: Path, horizon_s: float) -> float:
    """Every config file loads and the bag can be played at the graph's sample period (which
    is returned); ValueError (one line) otherwise. No process is started before this."""
    from hev_ecms_ros.bag.replay_input import load_replay_samples
    from hev_ecms_ros.core.ems.params import load_ecms_params
    from hev_ecms_ros.core.onboard import InputLimits, UpdateSchedule
    from hev_ecms_ros.core.powertrain import load_vehicle_params
    from hev_ecms_ros.core.predictor import load_predictor_params
    from hev_ecms_ros.core.scenario import load_scenario_config
    from hev_ecms_ros.nodes.params import node_defaults

    try:
        vehicle = load_vehicle_params()
        load_ecms_params()
        load_predictor_params()
        load_scenario_config()
        InputLimits.from_config(vehicle=vehicle)
        periods = {
            float(node_defaults(n).get("sample_period_s", 1.0))
            for n in ("history_node", "ecms_node", "plant_node")
        }
    except FileNotFoundError as exc:
        raise ValueError(f"config: {exc}") from None
    except ValueError as exc:
        raise ValueError(f"config: {exc}") from None
    if len(periods) != 1:
        raise ValueError(f"config: nodes.yaml sample_period_s differs between nodes: {periods}")
    dt = periods.pop()
    UpdateSchedule(horizon_s, dt)  # H a multiple of dt (ValueError naming horizon_s)
    load_replay_samples(bag, dt)
    return dt


def _ros_params(values: Mapping[str, object]) -> list[str]:
    out: list[str] = []
    for k, v in values.items():
        if v == "":
            continue  # rcl reads an empty value as unset; the declared default is ""
        out += ["-p", f"{k}:={v}"]
    return out


def launch(
    *,
    bag: str | Path | None = None,
    scenario: int | None = None,
    road: str = "flat",
    horizon_s: float = 900.0,
    lockstep: bool = True,
    rate: float = 1.0,
    record: str | Path | None = None,
    seed: int | None = None,
    env: Mapping[str, str] | None = None,
    log_dir: str | Path | None = None,
    node_args: Mapping[str, Sequence[str]] | None = None,
    namespace: str | None = None,
    params_file: str | Path | None = None,
    ros_args: Sequence[str] = (),
    ready_timeout_s: float = 60.0,
    run_timeout_s: float | None = None,
    sigint_timeout_s: float = SIGINT_TIMEOUT_S,
    on_finished: Callable[[LaunchResult], None] | None = None,
    sim_time_log: bool = False,
    foxglove_port: int | None = None,
    foxglove_host: str = "127.0.0.1",
    nodes: Sequence[str] | None = None,
) -> LaunchResult:
    """Run the graph once on a bag (or scenario N's bag on ``road``, flat or closed); return
    paths, exit codes and what failed. ValueError (bad arguments, bag or config) and
    DomainInUse are raised before any process starts.

    ``record``: the rosbag2 directory of the recording (must not exist); None records into
    ``out/runs/<bag>_<n>``. ``node_args`` adds argv per node (e.g. ``{"ecms_node":
    ["--ros-args", "-p", "gamma:=2.0"]}``); ``ros_args`` (ROS arguments: ``-r from:=to``,
    ``-p name:=value``) and ``params_file`` go to every node. ``namespace``: every node in
    that namespace (topics relative to it, /clock remapped into it). ``on_finished(result)``
    runs after every process stopped (the summary printing hook). ``sim_time_log``: the
    recorder logs sim time. ``foxglove_port`` / ``foxglove_host``: also start the Foxglove bridge
    there. ``nodes``: start only these nodes of the graph (module docstring).
    """
    t0 = time.monotonic()
    restore_sigint()
    if (bag is None) == (scenario is None):
        raise ValueError("launch: give exactly one of bag or scenario")
    if not (isinstance(horizon_s, int | float) and math.isfinite(horizon_s) and horizon_s > 0):
        raise ValueError(f"launch: horizon must be > 0 s, got {horizon_s}")
    if not lockstep and not (math.isfinite(rate) and rate > 0):
        raise ValueError(
            f"launch: --rate must be a positive real-time factor, got {rate:g} (a rate of 0 "
            "would never play; use --lockstep to run as fast as the graph allows)"
        )
    if run_timeout_s is not None and not run_timeout_s > 0:
        raise ValueError(f"launch: --timeout must be > 0 s, got {run_timeout_s}")
    ns = ""
    if namespace:
        if not NAMESPACE_RE.match(namespace):
            raise ValueError(f"launch: --namespace {namespace!r} is not a ROS namespace")
        ns = "/" + namespace.strip("/")
    if params_file is not None and not Path(params_file).is_file():
        raise FileNotFoundError(f"launch: params file not found: {params_file}")
    selected = tuple(ALL_NODES if nodes is None else nodes)
    bad = [n for n in selected if n not in ALL_NODES]
    if bad or not selected:
        raise ValueError(f"launch: unknown node(s) {bad}; nodes: {', '.join(ALL_NODES)}")
    selected = tuple(n for n in ALL_NODES if n in selected)  # graph order, no duplicates
    if record is not None and graph.RECORDER not in selected:
        raise ValueError("launch: a recording needs recorder_node among the nodes")
    if foxglove_port is not None and not 0 <= int(foxglove_port) <= 65535:
        raise ValueError(f"launch: --foxglove port must be in 0..65535, got {foxglove_port}")
    partial = selected != ALL_NODES
    bag_path = Path(bag) if bag is not None else default_bag(int(scenario or 0), road)
    if not bag_path.exists():
        raise FileNotFoundError(f"launch: bag not found: {bag_path}")
    genv = graph_env(env)
    genv.setdefault("PYTHONFAULTHANDLER", "1")
    dt = _with_config_env(genv, lambda: check_inputs(bag_path, float(horizon_s)))
    recording: Path | None = None
    if graph.RECORDER in selected:
        recording = (
            Path(record) if record is not None else _fresh_dir(Path("out/runs"), bag_path.name)
        )
    if recording is not None and recording.exists():
        raise ValueError(f"launch: recording {recording} already exists")
    lease: DomainLease | None = None
    settle = 0.0
    if genv.get("ROS_DOMAIN_ID"):
        try:
            domain_id = int(genv["ROS_DOMAIN_ID"])
        except ValueError:
            raise ValueError(f"ROS_DOMAIN_ID={genv['ROS_DOMAIN_ID']!r} is not an integer") from None
        if ns:
            settle = SHARED_DOMAIN_SETTLE_S if participants_on_domain(domain_id) else 0.0
        elif not partial:  # part of a graph: the rest of it may be on the domain already
            check_domain_free(domain_id)  # DomainInUse: another graph is there
        if 1 <= domain_id <= 100:
            lease = try_lease(domain_id)  # registers our use; held by a caller is fine
    else:
        lease = lease_domain()  # held until every process of the graph has stopped
        domain_id = lease.domain_id
        genv["ROS_DOMAIN_ID"] = str(domain_id)
    logs = Path(log_dir) if log_dir is not None else Path(tempfile.mkdtemp(prefix="hev_launch_"))
    logs.mkdir(parents=True, exist_ok=True)
    commands = node_commands(
        bag=bag_path,
        recording=recording,
        horizon_s=float(horizon_s),
        lockstep=lockstep,
        rate=float(rate),
        seed=seed,
        namespace=ns,
        params_file=params_file,
        ros_args=ros_args,
        node_args=node_args,
        sample_period_s=dt,
        graph_settle_s=settle,
        ready_timeout_s=ready_timeout_s,
        env=genv,
        sim_time_log=sim_time_log,
        foxglove_port=foxglove_port,
        foxglove_host=foxglove_host,
    )
    result = LaunchResult(
        bag_path, recording, None, log_dir=logs, domain_id=domain_id, namespace=ns
    )
    result.nodes = selected
    bridge = (BRIDGE_NODE,) if foxglove_port is not None else ()
    procs: dict[str, ManagedProcess] = {}
    try:
        for name in (graph.RECORDER, *bridge, *PROCESSING_NODES, graph.REPLAY):
            if name in selected or name in bridge:
                procs[name] = start_process(name, commands[name], genv, logs)
        _watch(procs, result, t0, run_timeout_s)
    except KeyboardInterrupt:
        if graph.REPLAY in procs:  # without the replay here, SIGINT is how the run ends
            result.failure = "interrupted (SIGINT): the run was stopped"
            result.detect_s, result.detect_epoch_s = time.monotonic() - t0, time.time()
    finally:
        order = [
            [procs[graph.REPLAY]] if graph.REPLAY in procs else [],
            [procs[n] for n in PROCESSING_NODES if n in procs],
            [procs[n] for n in (graph.RECORDER, BRIDGE_NODE) if n in procs],
        ]
        codes: dict[str, int | None] = {}
        for group in order:
            codes.update(stop_processes(group, sigint_timeout_s, 5.0, result.escalations))
        result.returncodes = {n: codes[n] for n in (*ALL_NODES, BRIDGE_NODE) if n in codes}
        result.replay_returncode = codes.get(graph.REPLAY)
        result.wall_time_s = time.monotonic() - t0
        if lease is not None:
            lease.release()
    _explain(result)
    if on_finished is not None:
        on_finished(result)
    return result


def node_commands(
    *,
    bag: Path,
    recording: Path | None,
    horizon_s: float,
    lockstep: bool = True,
    rate: float = 1.0,
    seed: int | None = None,
    namespace: str = "",
    params_file: str | Path | None = None,
    ros_args: Sequence[str] = (),
    node_args: Mapping[str, Sequence[str]] | None = None,
    sample_period_s: float = 1.0,
    graph_settle_s: float = 0.0,
    ready_timeout_s: float = 60.0,
    env: Mapping[str, str] | None = None,
    sim_time_log: bool = False,
    foxglove_port: int | None = None,
    foxglove_host: str = "127.0.0.1",
) -> dict[str, list[str]]:
    """The command line of every node of a launch (``namespace`` "" or "/ns"): the node's
    options, then ``--ros-args`` with the common parameters, the start-up handshake of
    :func:`hev_ecms_ros.graph.node_parameters`, the namespace remaps, the params file and the
    user's ROS arguments. With ``foxglove_port``, the Foxglove bridge's too (a consumer of
    every topic in the handshake). ``recording`` None: no recorder command (it runs on another
    host; the handshake still counts it). The handshake is the whole graph's, whichever of
    these commands a launch starts (``launch(nodes=...)``)."""
    extra = dict(node_args or {})
    bridge = (BRIDGE_NODE,) if foxglove_port is not None else ()
    handshake = graph.node_parameters((*ALL_NODES, *bridge))
    common = ["-p", f"horizon_s:={float(horizon_s)}"]
    if seed is not None:
        common += ["-p", f"seed:={int(seed)}"]
    if namespace:
        common += ["-r", f"__ns:={namespace}", "-r", f"/clock:={namespace}/clock"]
    if params_file is not None:
        common += ["--params-file", str(params_file)]
    plain: dict[str, list[str]] = {n: [] for n in (*ALL_NODES, *bridge)}
    if recording is None:
        del plain[graph.RECORDER]
    else:
        plain[graph.RECORDER] = [
            *("--output", str(recording)),
            *(["--sim-time-log"] if sim_time_log else []),
        ]
    if foxglove_port is not None:
        plain[BRIDGE_NODE] = ["--host", str(foxglove_host), "--port", str(int(foxglove_port))]
    plain[graph.REPLAY] = [
        "--bag",
        str(bag),
        "--wait-timeout-s",
        str(float(ready_timeout_s)),
        "--start-delay-s",
        str(READY_SETTLE_S),
        "--sample-period-s",
        str(float(sample_period_s)),
        "--graph-settle-s",
        str(float(graph_settle_s)),
        *(["--lockstep"] if lockstep else ["--rate", str(float(rate))]),
    ]
    out = {}
    for name in plain:
        ros = ["--ros-args", *common, *_ros_params(handshake[name]), *ros_args]
        out[name] = [*resolve_executable(name, env), *plain[name], *extra.get(name, []), *ros]
    return out


def _with_config_env(env: Mapping[str, str], fn: Callable[[], float]) -> float:
    """``fn()`` with the graph's HEV_ECMS_CONFIG_DIR (the config the nodes will read)."""
    key = "HEV_ECMS_CONFIG_DIR"
    old = os.environ.get(key)
    if env.get(key):
        os.environ[key] = env[key]
    try:
        return fn()
    finally:
        if old is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = old


def _watch(
    procs: dict[str, ManagedProcess],
    result: LaunchResult,
    t0: float,
    run_timeout_s: float | None,
) -> None:
    """Until the replay exits: a node that exits before it, or the run timeout, is a failure.
    Without the replay among ``procs`` (it runs on another host): until SIGINT (the caller's
    KeyboardInterrupt), a node that exits (a failure) or the run timeout (the end of the run)."""
    replay = procs.get(graph.REPLAY)
    deadline = None if run_timeout_s is None else t0 + run_timeout_s
    while True:
        if replay is None:
            time.sleep(0.1)
        else:
            try:
                if replay.popen.wait(0.1) != 0:
                    result.detect_s, result.detect_epoch_s = time.monotonic() - t0, time.time()
                return
            except subprocess.TimeoutExpired:
                pass
        for name, p in procs.items():
            if name != graph.REPLAY and not p.alive():
                code = p.popen.returncode
                what = (
                    "failed to start"
                    if code == 2
                    else f"was killed by signal {-code}"
                    if code < 0
                    else "exited"
                )
                when = "before the replay finished" if replay is not None else "during the run"
                result.failure = f"{name} {what} (exit code {code}) {when}"
                result.failed_node = name
                result.detect_s, result.detect_epoch_s = time.monotonic() - t0, time.time()
                return
        if deadline is not None and time.monotonic() > deadline:
            if replay is None:
                return  # the run here lasts run_timeout_s
            result.failure = (
                f"timeout: the run was stopped after {run_timeout_s:g} s (--timeout) before the "
                "replay finished; the recording is incomplete"
            )
            result.failed_node = graph.REPLAY
            result.detect_s, result.detect_epoch_s = time.monotonic() - t0, time.time()
            return


REPLAY_EXITS = {
    1: "the replay failed (start-up wait, stall or no answer)",
    2: "the replay refused its input",
    3: "a foreign graph joined the domain",
}


def _explain(result: LaunchResult) -> None:
    """Fill in ``failure`` from the exit codes when the watch found nothing."""
    code = result.replay_returncode
    if result.failure is None and code not in (0, None):
        what = REPLAY_EXITS.get(int(code), f"the replay exited with code {code}")
        lines = last_error_lines(result.log(graph.REPLAY), 1)
        result.failure = f"{what}: {lines[-1] if lines else ''}".rstrip(": ")
        result.failed_node = graph.REPLAY
        if result.detect_s is None:
            result.detect_s = result.wall_time_s
    if result.failure is None:
        bad = {n: c for n, c in result.returncodes.items() if c != 0}
        if bad:
            result.failure = f"node(s) did not exit cleanly: {bad}"
            result.failed_node = next(iter(bad))
