"""Start the node graph as separate processes (the `hev-ecms launch` engine).

Without ros2cli/launch (the PyPI wheels) this does what ``ros2 launch`` would: each node is its
own process, started as

1. ``ros2 run hev_ecms_ros <node>`` when ``ros2`` is on PATH, else
2. ``<prefix>/lib/hev_ecms_ros/<node>`` for the first prefix in AMENT_PREFIX_PATH whose ament
   index lists hev_ecms_ros (how ``ros2 run`` resolves it; a ``colcon build`` install), else
3. the console script next to the Python interpreter (``pip install``), else
4. ``python -m hev_ecms_ros.nodes.<node>``.

The environment gets AMENT_PREFIX_PATH (the interpreter prefix added: the wheels' ament index
lives there), a ROS_DOMAIN_ID (unless set: one leased for the run, ``hev_ecms_ros.domain``, so
two graphs on this machine never share a domain) and
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless the user set them. The launcher starts the
recorder and the processing nodes, waits until they are all in the graph with their
subscriptions (and the recorder's) matched, starts the replay, waits for it to finish and
stops every process (SIGINT, then SIGTERM, then SIGKILL after timeouts).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from hev_ecms_ros import topics
from hev_ecms_ros.ament import add_ament_prefix
from hev_ecms_ros.domain import DomainLease, lease_domain

PACKAGE = "hev_ecms_ros"
PROCESSING_NODES = ("history_node", "predictor_node", "ecms_node", "plant_node")
ALL_NODES = ("replay_node", *PROCESSING_NODES, "recorder_node")
# The Foxglove WebSocket bridge (hev_ecms_ros.nodes.foxglove_bridge): only with foxglove_port.
BRIDGE_NODE = "foxglove_bridge"
# Subscriptions that must be matched before the replay starts (DESIGN.md data flow):
# GNSS -> history + recorder; demand -> ecms + plant + recorder; fuel (the plant's float64 SoC)
# -> ecms + recorder; battery -> recorder (the lock-step replay subscribes it when it starts).
# Wall time the graph must stay subscribed before the replay plays (discovery settles).
READY_SETTLE_S = 0.5
READY_SUBSCRIBERS: dict[str, int] = {
    "/gnss/fix": 2,
    "/gnss/vel": 2,
    "/hev/demand": 3,
    "/hev/fuel": 2,
    "/hev/battery": 1,
}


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
    return env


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
    return [sys.executable, "-m", f"{PACKAGE}.nodes.{node}"]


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
    nodes: tuple[str, ...] = ALL_NODES  # the nodes this launch started (``launch(nodes=...)``)

    @property
    def ok(self) -> bool:
        replay_ok = self.replay_returncode == 0 or "replay_node" not in self.nodes
        return replay_ok and all(c == 0 for c in self.returncodes.values())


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
    procs: Sequence[ManagedProcess], sigint_timeout_s: float = 10.0, term_timeout_s: float = 5.0
) -> dict[str, int | None]:
    """SIGINT every process, wait; SIGTERM the ones left, wait; SIGKILL the rest."""
    for sig, timeout in ((signal.SIGINT, sigint_timeout_s), (signal.SIGTERM, term_timeout_s)):
        for p in procs:
            if p.alive():
                p.popen.send_signal(sig)
        deadline = time.monotonic() + timeout
        for p in procs:
            try:
                p.popen.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
    for p in procs:
        if p.alive():
            p.popen.kill()
            p.popen.wait()
    return {p.name: p.popen.returncode for p in procs}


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
    ready_timeout_s: float = 60.0,
    run_timeout_s: float | None = None,
    on_finished: Callable[[LaunchResult], None] | None = None,
    foxglove_port: int | None = None,
    foxglove_host: str = "127.0.0.1",
    nodes: Sequence[str] | None = None,
) -> LaunchResult:
    """Run the graph once on a bag (or scenario N's bag on ``road``, flat or closed); return
    paths and exit codes.

    ``record``: the rosbag2 directory of the recording (must not exist); None records into
    ``out/runs/<bag>_<n>``. ``node_args`` adds argv per node (e.g. ``{"ecms_node":
    ["--ros-args", "-p", "gamma:=2.0"]}``). ``on_finished(result)`` runs after every process
    stopped (the summary printing hook).
    """
    t0 = time.monotonic()
    if (bag is None) == (scenario is None):
        raise ValueError("launch: give exactly one of bag or scenario")
    if not horizon_s > 0:
        raise ValueError(f"launch: horizon must be > 0 s, got {horizon_s}")
    if not lockstep and not rate > 0:
        raise ValueError(f"launch: rate must be > 0, got {rate}")
    selected = tuple(ALL_NODES if nodes is None else nodes)
    bad = [n for n in selected if n not in ALL_NODES]
    if bad or not selected:
        raise ValueError(f"launch: unknown node(s) {bad}; nodes: {', '.join(ALL_NODES)}")
    if record is not None and "recorder_node" not in selected:
        raise ValueError("launch: a recording needs recorder_node among the nodes")
    bag_path = Path(bag) if bag is not None else default_bag(int(scenario or 0), road)
    if not bag_path.exists():
        raise FileNotFoundError(f"launch: bag not found: {bag_path}")
    genv = graph_env(env)
    lease: DomainLease | None = None
    if not genv.get("ROS_DOMAIN_ID"):
        lease = lease_domain()  # held until every process of the graph has stopped
        genv["ROS_DOMAIN_ID"] = str(lease.domain_id)
    domain_id = int(genv["ROS_DOMAIN_ID"])
    logs = Path(log_dir) if log_dir is not None else Path(tempfile.mkdtemp(prefix="hev_launch_"))
    logs.mkdir(parents=True, exist_ok=True)
    recording: Path | None = None
    if "recorder_node" in selected:
        recording = (
            Path(record) if record is not None else _fresh_dir(Path("out/runs"), bag_path.name)
        )
    if recording is not None and recording.exists():
        raise ValueError(f"launch: recording {recording} already exists")
    extra = dict(node_args or {})
    common = ["--ros-args", "-p", f"horizon_s:={float(horizon_s)}"]
    if seed is not None:
        common += ["-p", f"seed:={int(seed)}"]
    procs: list[ManagedProcess] = []
    replay: ManagedProcess | None = None
    result = LaunchResult(bag_path, recording, None, log_dir=logs, domain_id=domain_id)
    result.nodes = selected
    try:
        if recording is not None:
            rec_argv = [*resolve_executable("recorder_node", genv), "--output", str(recording)]
            procs.append(
                start_process(
                    "recorder_node", [*rec_argv, *extra.get("recorder_node", [])], genv, logs
                )
            )
        if foxglove_port is not None:
            argv = [
                *resolve_executable(BRIDGE_NODE, genv),
                *("--host", str(foxglove_host), "--port", str(int(foxglove_port))),
                *extra.get(BRIDGE_NODE, []),
            ]
            procs.append(start_process(BRIDGE_NODE, argv, genv, logs))
        for name in (n for n in PROCESSING_NODES if n in selected):
            argv = [*resolve_executable(name, genv), *extra.get(name, []), *common]
            procs.append(start_process(name, argv, genv, logs))
        # The replay starts with the others (its start-up and discovery overlap theirs) and
        # plays only once the whole graph is subscribed: its own GNSS publishers matched by
        # history + recorder, and READY_SUBSCRIBERS graph-wide (+ its own battery subscription
        # (lock-step pacing, end-of-replay drain).
        ready = {t: n + (foxglove_port is not None) for t, n in READY_SUBSCRIBERS.items()}
        ready[topics.BATTERY.name] = ready.get(topics.BATTERY.name, 0) + 1  # the replay's own
        gnss = {topics.GNSS_FIX.name, topics.GNSS_VEL.name}
        replay_argv = [
            *resolve_executable("replay_node", genv),
            "--bag",
            str(bag_path),
            "--expected-subscribers",
            str(min(ready[t] for t in gnss)),
            "--ready-topics",
            ",".join(f"{t}:{n}" for t, n in ready.items() if t not in gnss),
            "--wait-timeout-s",
            str(float(ready_timeout_s)),
            "--start-delay-s",
            str(READY_SETTLE_S),
            *(["--lockstep"] if lockstep else ["--rate", str(float(rate))]),
            *extra.get("replay_node", []),
        ]
        if "replay_node" in selected:
            replay = start_process("replay_node", replay_argv, genv, logs)
        deadline = None if run_timeout_s is None else time.monotonic() + run_timeout_s
        while True:
            try:
                if replay is None:  # the replay runs elsewhere: until SIGINT
                    time.sleep(0.2)
                else:
                    result.replay_returncode = replay.popen.wait(0.2)
                    break
            except subprocess.TimeoutExpired:
                pass
            except KeyboardInterrupt:
                if replay is not None:
                    raise
                break
            dead = {p.name: p.popen.returncode for p in procs if not p.alive()}
            if dead:
                raise RuntimeError(
                    f"launch: node(s) exited before the replay finished: {dead}; logs in {logs}"
                )
            if deadline is not None and time.monotonic() > deadline:
                result.replay_returncode = None
                break
    finally:
        if replay is not None and replay.alive():
            stop_processes([replay])
        codes = stop_processes(procs)
        if replay is not None:
            codes["replay_node"] = replay.popen.returncode
            result.replay_returncode = replay.popen.returncode
        result.returncodes = codes
        result.wall_time_s = time.monotonic() - t0
        if lease is not None:
            lease.release()
    if on_finished is not None:
        on_finished(result)
    return result
