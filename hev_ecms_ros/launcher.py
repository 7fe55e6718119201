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
participants, so two graphs on this machine never share a domain) and
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless the user set them. A domain the user set is
refused when another graph's participants are on it (in the root namespace; a graph in its own
namespace may share a domain, and the replay's node-list check refuses a second graph in the
same namespace): :func:`hev_ecms_ros.domain.graph_domain`.

Before any process starts, the bag is checked (``bag.replay_input``: a missing GNSS topic or
fixes too far apart to bridge are refused) and every config file is loaded: bad input is
one error line, exit code 2, nothing started. Then every node starts at once, with the start-up
handshake of :mod:`hev_ecms_ros.graph` (each publisher -> consumer pair matched before the
replay plays), ``--namespace`` (``-r __ns:=/NS`` and ``/clock`` remapped into it), a params
file and ROS arguments passed through to every node. The launcher waits for the replay; a node
that exits before it ends the run at once (its last error lines and log are reported), and
``run_timeout_s`` bounds the whole run. Every process is stopped in order (replay, processing
nodes, recorder last so that it drains everything), each with the escalation of
:func:`hev_ecms_ros.supervisor.stop_processes`; which node needed which signal is reported.
:attr:`LaunchResult.ok` is true only when every process exited 0 and nothing failed.

``compose`` starts one process instead, hev_ecms_ros.nodes.container (``python -m
hev_ecms_ros.nodes.entry container``, with this interpreter), holding every node of the
launch, each built from the arguments it would have had as a process; the container stops
them in the same order. Its exit code is the run's (``container=<code>``: the replay's when
it finished, 0 after SIGINT, 1 when a node's callback raised, 2 for a bad parameter; the
container's module docstring) and the replay's exit code is taken to be it.

``foxglove_port`` also starts the Foxglove bridge (hev_ecms_ros.nodes.foxglove_bridge), a
consumer of every topic in the handshake (each node waits for it to match), stopped with the
recorder. ``nodes`` starts only some nodes of the graph (the others run on another host, README
"The graph on two machines"); the handshake still covers the whole graph, wherever each node
runs, and the domain is then not required to be free (the rest of the graph is on it). A
launch without the replay runs until SIGINT (or ``run_timeout_s``).

Where the parts are: the options and their checks, :mod:`hev_ecms_ros.launch_options`; the
domain policy, :func:`hev_ecms_ros.domain.graph_domain`; starting, watching and stopping
processes and reading their logs, :mod:`hev_ecms_ros.supervisor`. This module puts them
together: the environment and command line of every node, the input checks, the verdict.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

from hev_ecms_ros import graph, topics
from hev_ecms_ros.ament import add_ament_prefix
from hev_ecms_ros.domain import graph_domain
from hev_ecms_ros.launch_options import (
    ALL_NODES,
    BACKGROUND_NODES,
    BRIDGE_NODE,
    PROCESSING_NODES,
    LaunchOptions,
)
from hev_ecms_ros.supervisor import (
    TERM_TIMEOUT_S,
    Ending,
    ManagedProcess,
    last_error_lines,
    remove_stale_shm_segments,
    restore_sigint,
    start_process,
    stop_processes,
    watch,
)

if TYPE_CHECKING:
    from hev_ecms_ros.core.cycles.road_check import RoadCheck

T = TypeVar("T")

PACKAGE = "hev_ecms_ros"
# Wall time between "every node ready" and the replay's first sample (its start_delay_s). None:
# every publisher -> consumer pair of the graph is in the handshake, matched on both sides
# (each node checks its publishers' and its subscriptions' counts before it reports ready), so
# a reliable writer holds each first sample for a reader it has matched.
READY_SETTLE_S = 0.0
# A live run's recording under out/runs/ (no bag to name it after), and its domain when the
# user set none: ROS 2's default domain, where a driver started without ROS_DOMAIN_ID publishes.
LIVE_RECORDING_STEM = "live"
LIVE_DEFAULT_DOMAIN = "0"
# Fast DDS discovery timing of the graph (config/fastdds_discovery.xml, see graph_env), given
# to Fast DDS through its standard profiles variable (Fast DDS 2.x: Jazzy's); the RMWs that read it.
DISCOVERY_PROFILE = "fastdds_discovery.xml"
FASTDDS_PROFILES_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"
FASTDDS_RMWS = ("", "rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp")
# Exit codes of ``hev-ecms launch``
EXIT_OK = 0
EXIT_FAILED = 1
EXIT_REFUSED = 2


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
class LaunchResult:
    bag: Path | None  # None: a live run (LaunchOptions.live)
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
    # the nodes that ran in one process (graph.CONTAINER, ``compose=``); () when not composed
    composed: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        replay_ok = self.replay_returncode == 0 or graph.REPLAY not in self.nodes
        return self.failure is None and replay_ok and all(c == 0 for c in self.returncodes.values())

    def log(self, node: str) -> Path:
        return self.log_dir / f"{node}.log"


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


def check_inputs(bag: Path | None, horizon_s: float) -> float:
    """Every config file loads and the bag (None: a live run, no bag) can be played at the
    graph's sample period (which is returned); ValueError (one line) otherwise. No process is
    started before this."""
    from hev_ecms_ros.bag.replay_input import index_replay_bag
    from hev_ecms_ros.core.cycle_predictor import load_predictor_params
    from hev_ecms_ros.core.ems.params import load_ecms_params
    from hev_ecms_ros.core.onboard import InputLimits, UpdateSchedule
    from hev_ecms_ros.core.powertrain import load_vehicle_params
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
    if bag is not None:
        index_replay_bag(bag, dt)
    return dt


def _ros_params(values: Mapping[str, object]) -> list[str]:
    out: list[str] = []
    for k, v in values.items():
        if v == "":
            continue  # rcl reads an empty value as unset; the declared default is ""
        out += ["-p", f"{k}:={v}"]
    return out


def launch(
    options: LaunchOptions, *, on_finished: Callable[[LaunchResult], None] | None = None
) -> LaunchResult:
    """Run the graph once as ``options`` say; return paths, exit codes and what failed.
    ValueError (bag, recording or config) and DomainInUse are raised before any process
    starts (the options were checked when they were built). ``on_finished(result)`` runs after
    every process stopped (the summary printing hook)."""
    t0 = time.monotonic()
    restore_sigint()
    opts = options
    selected = opts.selected
    bag_path: Path | None = None
    if not opts.live:
        bag_path = (
            Path(opts.bag)
            if opts.bag is not None
            else default_bag(int(opts.scenario or 0), opts.road)
        )
        if not bag_path.exists():
            raise FileNotFoundError(f"launch: bag not found: {bag_path}")
    genv = graph_env(opts.env)
    genv.setdefault("PYTHONFAULTHANDLER", "1")
    dt = _with_config_env(genv, lambda: check_inputs(bag_path, float(opts.horizon_s)))
    if opts.route is not None:
        # a bad route file: one line now; the preview against the bag's road: route_check:
        check = _with_config_env(genv, lambda: check_route(opts, bag_path, dt))
        if check is not None:
            print(check.line, flush=True)
    recording: Path | None = None
    if graph.RECORDER in selected:
        stem = bag_path.name if bag_path is not None else LIVE_RECORDING_STEM
        recording = (
            Path(opts.record) if opts.record is not None else _fresh_dir(Path("out/runs"), stem)
        )
    if recording is not None and recording.exists():
        raise ValueError(f"launch: recording {recording} already exists")
    if opts.live:
        # the driver is a participant of the domain: ROS's own default domain unless the user
        # set one, and never required free (as a partial graph: the driver is on it)
        genv.setdefault("ROS_DOMAIN_ID", LIVE_DEFAULT_DOMAIN)
    domain = graph_domain(genv, namespaced=bool(opts.ns), partial=opts.partial or opts.live)
    logs = (
        Path(opts.log_dir)
        if opts.log_dir is not None
        else Path(tempfile.mkdtemp(prefix="hev_launch_"))
    )
    logs.mkdir(parents=True, exist_ok=True)
    arguments = node_arguments(
        opts, bag=bag_path, recording=recording, sample_period_s=dt, graph_settle_s=domain.settle_s
    )
    result = LaunchResult(
        bag_path, recording, None, log_dir=logs, domain_id=domain.domain_id, namespace=opts.ns
    )
    result.nodes = selected
    procs: dict[str, ManagedProcess] = {}
    start = [
        n
        for n in (graph.RECORDER, *opts.bridge, *PROCESSING_NODES, graph.REPLAY)
        if n in selected or n in opts.bridge
    ]
    result.composed = tuple(start) if opts.compose else ()
    # the process whose exit ends the run: the replay's (a container holds it when composed)
    lead = graph.CONTAINER if opts.compose and graph.REPLAY in selected else graph.REPLAY
    try:
        if opts.compose:
            argv = container_command({n: arguments[n] for n in start})
            procs[graph.CONTAINER] = start_process(graph.CONTAINER, argv, genv, logs)
        else:
            nice = opts.nice_of_background
            for name in start:
                argv = [*resolve_executable(name, genv), *arguments[name]]
                procs[name] = start_process(
                    name, argv, genv, logs, nice=nice if name in BACKGROUND_NODES else 0
                )
        _judge(watch(procs, lead, t0, opts.run_timeout_s), result, procs, opts)
    except KeyboardInterrupt:
        if lead in procs:  # without the replay here, SIGINT is how the run ends
            result.failure = "interrupted (SIGINT): the run was stopped"
            result.detect_s, result.detect_epoch_s = time.monotonic() - t0, time.time()
    finally:
        order = [
            [procs[graph.REPLAY]] if graph.REPLAY in procs else [],
            [procs[n] for n in PROCESSING_NODES if n in procs],
            [procs[n] for n in (graph.RECORDER, BRIDGE_NODE, graph.CONTAINER) if n in procs],
        ]
        codes: dict[str, int | None] = {}
        for group in order:
            codes.update(
                stop_processes(group, opts.sigint_timeout_s, TERM_TIMEOUT_S, result.escalations)
            )
        names = (*ALL_NODES, BRIDGE_NODE, graph.CONTAINER)
        result.returncodes = {n: codes[n] for n in names if n in codes}
        result.replay_returncode = codes.get(lead) if graph.REPLAY in selected else None
        result.wall_time_s = time.monotonic() - t0
        # every process of the launch is down: the shared-memory segments they left (they end
        # without rclpy's teardown), and any other dead process's, are freed
        remove_stale_shm_segments()
        domain.release()
    _explain(result)
    if on_finished is not None:
        on_finished(result)
    return result


def container_command(arguments: Mapping[str, Sequence[str]]) -> list[str]:
    """The command line of a container (hev_ecms_ros.nodes.container) holding the nodes of
    ``arguments`` (:func:`node_arguments`'s, in start order), run by this interpreter."""
    spec = [[name, list(argv)] for name, argv in arguments.items()]
    return [
        sys.executable,
        "-m",
        f"{PACKAGE}.nodes.entry",
        graph.CONTAINER,
        "--spec",
        json.dumps(spec),
    ]


def node_commands(
    options: LaunchOptions,
    *,
    bag: Path | None,
    recording: Path | None,
    sample_period_s: float = 1.0,
    graph_settle_s: float = 0.0,
    env: Mapping[str, str] | None = None,
) -> dict[str, list[str]]:
    """The command line of every node of a launch: its executable
    (:func:`resolve_executable`) and :func:`node_arguments`."""
    args = node_arguments(
        options,
        bag=bag,
        recording=recording,
        sample_period_s=sample_period_s,
        graph_settle_s=graph_settle_s,
    )
    return {name: [*resolve_executable(name, env), *argv] for name, argv in args.items()}


def node_arguments(
    options: LaunchOptions,
    *,
    bag: Path | None,
    recording: Path | None,
    sample_period_s: float = 1.0,
    graph_settle_s: float = 0.0,
) -> dict[str, list[str]]:
    """The arguments of every node of a launch of ``options`` on ``bag`` (the bag path as
    resolved), recording into ``recording``: the node's options, then ``--ros-args`` with the
    common parameters, the start-up handshake of :func:`hev_ecms_ros.graph.node_parameters`,
    the namespace remaps, the params file and the user's ROS arguments. With
    ``foxglove_port``, the Foxglove bridge's too (a consumer of every topic in the handshake).
    ``recording`` None: no recorder command (it runs on another host; the handshake still
    counts it). The handshake is the whole graph's, whichever of these commands a launch
    starts (``LaunchOptions.nodes``)."""
    o = options
    extra = dict(o.node_args or {})
    bridge = o.bridge
    handshake = graph.node_parameters((*o.graph, *bridge))
    common = ["-p", f"horizon_s:={float(o.horizon_s)}"]
    if o.live:
        common += live_ros_args(o)
    if o.seed is not None:
        common += ["-p", f"seed:={int(o.seed)}"]
    if o.ns:
        common += ["-r", f"__ns:={o.ns}", "-r", f"/clock:={o.ns}/clock"]
    if o.params_file is not None:
        common += ["--params-file", str(o.params_file)]
    plain: dict[str, list[str]] = {n: [] for n in (*o.graph, *bridge)}
    if recording is None:
        del plain[graph.RECORDER]
    else:
        plain[graph.RECORDER] = [
            *("--output", str(recording)),
            *(["--sim-time-log"] if o.sim_time_log else []),
        ]
    if o.foxglove_port is not None:
        plain[BRIDGE_NODE] = ["--host", str(o.foxglove_host), "--port", str(int(o.foxglove_port))]
    if bag is None:
        plain.pop(graph.REPLAY, None)
    else:
        plain[graph.REPLAY] = _replay_args(o, bag, sample_period_s, graph_settle_s)
    out = {}
    ecms_params = [] if o.strategy is None else ["-p", f"strategy:={o.strategy}"]
    if o.live:  # a vehicle's split never waits for a prediction (EmsSequencer)
        ecms_params += ["-p", "wait_for_prediction:=false"]
    if ecms_params and graph.ECMS in plain:
        extra[graph.ECMS] = [*extra.get(graph.ECMS, []), "--ros-args", *ecms_params]
    for name in plain:
        ros = ["--ros-args", *common, *_ros_params(handshake[name]), *o.ros_args]
        out[name] = [*plain[name], *extra.get(name, []), *ros]
    return out


def live_ros_args(options: LaunchOptions) -> list[str]:
    """The ROS arguments of every node of a live run: the system clock (``use_sim_time``
    off, ``wall_clock`` on: no /clock is published, so the predictor's and the recorder's time
    is not the newest /clock but the system clock) and the driver's topics remapped onto the
    graph's GNSS topics (relative names, so a namespace applies to both)."""
    out = ["-p", "use_sim_time:=false", "-p", "wall_clock:=true"]
    for topic, name in ((topics.GNSS_FIX, options.fix_topic), (topics.GNSS_VEL, options.vel_topic)):
        if name is not None and name.strip("/") != topic.relative:
            out += ["-r", f"{topic.relative}:={name}"]
    return out


def _replay_args(
    o: LaunchOptions, bag: Path, sample_period_s: float, graph_settle_s: float
) -> list[str]:
    return [
        "--bag",
        str(bag),
        "--wait-timeout-s",
        str(float(o.ready_timeout_s)),
        "--start-delay-s",
        str(READY_SETTLE_S),
        "--sample-period-s",
        str(float(sample_period_s)),
        "--graph-settle-s",
        str(float(graph_settle_s)),
        *(["--lockstep"] if o.lockstep else ["--rate", str(float(o.rate))]),
        *(["--route", str(Path(o.route).resolve())] if o.route is not None else []),
        *(["--route-preview"] if o.route is None and o.uses_preview else []),
    ]


def check_route(
    options: LaunchOptions, bag: Path | None, dt: float | None = None
) -> RoadCheck | None:
    """The route file of ``options`` read (``commands.route_input``), and, when the ecms node's
    strategy plans over it, compared with the road the ``bag`` drives
    (``cycles.road_check.compare_with_road`` against the bag's own road as the replay publishes
    it without a route file, and its fixes' places, at the sample period ``dt``, default
    config/nodes.yaml's): that ``RoadCheck`` (its ``line`` the ``route_check:`` line; a
    preview that parts from the road is a warning, the run goes on), None when nothing was
    compared. ValueError / FileNotFoundError (one line) for a bad route file, before any
    process starts."""
    from hev_ecms_ros.commands.route_input import read_route_file

    if options.route is None:
        return None
    preview = read_route_file(options.route)
    if not (options.uses_preview and bag is not None):
        return None
    if dt is None:
        from hev_ecms_ros.nodes.params import node_defaults

        dt = float(node_defaults("replay_node").get("sample_period_s", 1.0))
    from hev_ecms_ros.bag.replay_input import bag_road
    from hev_ecms_ros.core.cycles.road_check import compare_with_road

    road, where = bag_road(bag, dt)
    return compare_with_road(preview, road, positions=where)


def _with_config_env(env: Mapping[str, str], fn: Callable[[], T]) -> T:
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


def _judge(
    end: Ending,
    result: LaunchResult,
    procs: Mapping[str, ManagedProcess],
    options: LaunchOptions,
) -> None:
    """What the end of the watch (:class:`hev_ecms_ros.supervisor.Ending`) means for the run:
    the replay's exit (a failure only by its code, see :func:`_explain`), a node that exited
    first, or the run timeout (without the replay here: the end of the run)."""
    here = graph.REPLAY in procs
    if end.kind == "lead":
        if end.code != 0:
            result.detect_s, result.detect_epoch_s = end.at_s, end.at_epoch_s
        return
    if end.kind == "exited":
        code = int(end.code or 0)  # an exited process has its code
        what = (
            "failed to start"
            if code == 2
            else f"was killed by signal {-code}"
            if code < 0
            else "exited"
        )
        when = "before the replay finished" if here else "during the run"
        result.failure = f"{end.name} {what} (exit code {code}) {when}"
        result.failed_node = end.name
    elif here:  # the run timeout
        result.failure = (
            f"timeout: the run was stopped after {options.run_timeout_s:g} s (--timeout) before "
            "the replay finished; the recording is incomplete"
        )
        result.failed_node = graph.REPLAY
    else:
        return  # the run here lasts run_timeout_s
    result.detect_s, result.detect_epoch_s = end.at_s, end.at_epoch_s


REPLAY_EXITS = {
    1: "the replay failed (start-up wait, stall or no answer)",
    2: "the replay refused its input",
    graph.EXIT_FOREIGN_GRAPH: "a foreign graph joined the domain",
}
# the container's code (nodes/container.py): the replay's, or what stopped one of its nodes
COMPOSED_EXITS = {
    1: "the replay failed (start-up wait, stall or no answer), or a node's callback raised",
    2: "the replay refused its input, or a node's parameter is invalid",
    graph.EXIT_FOREIGN_GRAPH: REPLAY_EXITS[graph.EXIT_FOREIGN_GRAPH],
}


def _foreign_data_line(log: Path) -> str:
    """The recorder's foreign-data error line in its log (graph.ForeignData.describe), or ''."""
    try:
        lines = log.read_text(errors="replace").splitlines()
    except OSError:
        return ""
    found = [ln.strip() for ln in lines if graph.FOREIGN_DATA in ln]
    return found[0] if found else ""


def _explain(result: LaunchResult) -> None:
    """Fill in ``failure`` from the exit codes when the watch found nothing."""
    code = result.replay_returncode
    if result.failure is None and code not in (0, None):
        what = REPLAY_EXITS.get(int(code), f"the replay exited with code {code}")
        lead = graph.REPLAY
        if result.composed:
            lead = graph.CONTAINER
            why = COMPOSED_EXITS.get(int(code), "a node failed")
            what = f"the composed graph exited with code {code} ({why})"
        lines = last_error_lines(result.log(lead), 1)
        if result.composed and code == graph.EXIT_FOREIGN_GRAPH:
            # the recorder's line names the topic and the publisher, when it was the witness
            found = _foreign_data_line(result.log(lead))
            lines = [found] if found else lines
        result.failure = f"{what}: {lines[-1] if lines else ''}".rstrip(": ")
        result.failed_node = lead
        if result.detect_s is None:
            result.detect_s = result.wall_time_s
    if (
        result.failure is None
        and result.returncodes.get(graph.RECORDER) == graph.EXIT_FOREIGN_GRAPH
    ):
        # the recorder recorded a foreign graph's data after the replay's last look
        what = REPLAY_EXITS[graph.EXIT_FOREIGN_GRAPH]
        result.failure = f"{what}: {_foreign_data_line(result.log(graph.RECORDER))}".rstrip(": ")
        result.failed_node = graph.RECORDER
        if result.detect_s is None:
            result.detect_s = result.wall_time_s
    if result.failure is None:
        bad = {n: c for n, c in result.returncodes.items() if c != 0}
        if bad:
            result.failure = f"node(s) did not exit cleanly: {bad}"
            result.failed_node = next(iter(bad))
