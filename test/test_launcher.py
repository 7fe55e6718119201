"""Launcher executable resolution, the graph environment, the node command lines, the launch
file, reading node logs (``supervisor``), and a real ``colcon build`` whose installed node
executables start and stop cleanly."""

from __future__ import annotations

import ast
import itertools
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import pytest

from hev_ecms_ros import launch_options, launcher, supervisor
from hev_ecms_ros.launch_options import LaunchOptions

from .conftest import REPO

NODES = re.findall(r'"(\w+_node)"', (REPO / "setup.py").read_text())


def test_setup_lists_every_node() -> None:
    assert set(NODES) == set(launch_options.ALL_NODES)


def test_graph_env_defaults_and_user_values() -> None:
    env = launcher.graph_env({"PATH": "/usr/bin"})
    assert "ROS_DOMAIN_ID" not in env  # launch() leases one
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert sys.prefix in env["AMENT_PREFIX_PATH"].split(os.pathsep)
    user = launcher.graph_env(
        {
            "ROS_DOMAIN_ID": "42",
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
            "AMENT_PREFIX_PATH": "/a",
        }
    )
    assert user["ROS_DOMAIN_ID"] == "42"
    assert user["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    assert user["AMENT_PREFIX_PATH"].split(os.pathsep)[0] == "/a"


def test_restore_sigint_from_another_thread_leaves_the_handler_alone() -> None:
    """launch() from a thread of a process that ignores SIGINT (a background job) must not
    fail: Python sets signal handlers only from the main thread."""
    import threading

    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    errors: list[BaseException] = []

    def call() -> None:
        try:
            supervisor.restore_sigint()
        except BaseException as exc:
            errors.append(exc)

    try:
        t = threading.Thread(target=call)
        t.start()
        t.join()
        assert errors == [] and signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        supervisor.restore_sigint()  # from the main thread: Python's handler back
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, old)


def test_graph_env_gives_fast_dds_the_discovery_profile_unless_the_user_has_one(
    tmp_path: Path,
) -> None:
    """Fast DDS gets config/fastdds_discovery.xml through its standard profiles variable; a
    profile of the user's and another RMW are left alone."""
    key = launcher.FASTDDS_PROFILES_ENV
    env = launcher.graph_env({"PATH": "/usr/bin"})
    profile = Path(env[key])
    assert profile.name == launcher.DISCOVERY_PROFILE and profile.is_file()
    tree = ElementTree.parse(profile)  # well-formed, a default participant profile
    ns = {"d": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    part = tree.getroot().find("d:profiles/d:participant", ns)
    assert part is not None and part.get("is_default_profile") == "true"
    ann = part.find("d:rtps/d:builtin/d:discovery_config/d:initialAnnouncements/d:count", ns)
    assert ann is not None and int(str(ann.text)) > 5  # more than Fast DDS's default
    assert launcher.graph_env({"RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"})[key] == str(profile)
    mine = str(tmp_path / "mine.xml")
    assert launcher.graph_env({key: mine})[key] == mine
    assert key not in launcher.graph_env({"FASTDDS_DEFAULT_PROFILES_FILE": mine})
    assert key not in launcher.graph_env({"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"})
    # a config directory of the user's that has the file wins
    (tmp_path / launcher.DISCOVERY_PROFILE).write_text(profile.read_text())
    own = launcher.graph_env({"HEV_ECMS_CONFIG_DIR": str(tmp_path)})[key]
    assert own == str(tmp_path / launcher.DISCOVERY_PROFILE)


def test_resolution_prefers_ros2_then_ament_then_console_script(tmp_path: Path) -> None:
    # 1. ros2 on PATH
    bindir = tmp_path / "bin"
    bindir.mkdir()
    ros2 = bindir / "ros2"
    ros2.write_text("#!/bin/sh\n")
    ros2.chmod(0o755)
    assert launcher.resolve_executable("plant_node", {"PATH": str(bindir)}) == [
        str(ros2),
        "run",
        "hev_ecms_ros",
        "plant_node",
    ]
    # 2. ament index prefix with lib/hev_ecms_ros/<node>
    prefix = tmp_path / "install"
    (prefix / "share/ament_index/resource_index/packages").mkdir(parents=True)
    (prefix / "share/ament_index/resource_index/packages/hev_ecms_ros").write_text("")
    (prefix / "lib/hev_ecms_ros").mkdir(parents=True)
    exe = prefix / "lib/hev_ecms_ros/plant_node"
    exe.write_text("#!/bin/sh\n")
    exe.chmod(0o755)
    env = {"PATH": "/nonexistent", "AMENT_PREFIX_PATH": f"/nope{os.pathsep}{prefix}"}
    assert launcher.resolve_executable("plant_node", env) == [str(exe)]
    # a prefix without the ament marker does not count
    (prefix / "share/ament_index/resource_index/packages/hev_ecms_ros").unlink()
    got = launcher.resolve_executable("plant_node", env)
    # 3. the console script next to the interpreter (pip install)
    assert got == [str(Path(sys.executable).parent / "plant_node")]
    with pytest.raises(ValueError, match="unknown node"):
        launcher.resolve_executable("nope_node", env)


def test_launch_file_compiles() -> None:
    src = (REPO / "launch" / "hev_graph.launch.py").read_text()
    tree = ast.parse(src)
    assert any(
        isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description"
        for n in tree.body
    )
    compile(src, "hev_graph.launch.py", "exec")


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    colcon = Path(sys.executable).parent / "colcon"
    if not colcon.exists():
        pytest.skip("colcon not installed")
    base = tmp_path_factory.mktemp("colcon")
    res = subprocess.run(
        [
            str(colcon),
            "build",
            "--base-paths",
            str(REPO),
            "--build-base",
            str(base / "build"),
            "--install-base",
            str(base / "install"),
        ],
        cwd=base,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    return base / "install"


@pytest.mark.ros
def test_colcon_installs_every_node(colcon_install: Path) -> None:
    lib = colcon_install / "hev_ecms_ros" / "lib" / "hev_ecms_ros"
    for node in NODES:
        assert (lib / node).is_file() and os.access(lib / node, os.X_OK), node
    share = colcon_install / "hev_ecms_ros" / "share"
    assert (share / "ament_index/resource_index/packages/hev_ecms_ros").is_file()
    assert (share / "hev_ecms_ros/config/nodes.yaml").is_file()
    assert (share / "hev_ecms_ros/launch/hev_graph.launch.py").is_file()


def _install_env(ros_env: dict[str, str], install: Path) -> dict[str, str]:
    prefix = install / "hev_ecms_ros"
    env = dict(ros_env)
    env["AMENT_PREFIX_PATH"] = os.pathsep.join([str(prefix), env.get("AMENT_PREFIX_PATH", "")])
    site = next((prefix / "lib").glob("python3*/site-packages"))
    env["PYTHONPATH"] = os.pathsep.join([str(site), env.get("PYTHONPATH", "")])
    env["PATH"] = os.pathsep.join(
        p for p in env.get("PATH", "").split(os.pathsep) if not shutil.which("ros2", path=p)
    )
    return env


@pytest.mark.ros
def test_installed_nodes_start_and_stop(
    colcon_install: Path, ros_env: dict[str, str], tmp_path: Path
) -> None:
    env = _install_env(ros_env, colcon_install)
    lib = colcon_install / "hev_ecms_ros" / "lib" / "hev_ecms_ros"
    for node in NODES:
        argv = launcher.resolve_executable(node, env)
        assert argv == [str(lib / node)]  # the launcher in ament mode uses them
        res = subprocess.run([*argv, "--help"], env=env, capture_output=True, text=True, timeout=60)
        assert res.returncode == 0, f"{node}: {res.stdout}{res.stderr}"
        assert "usage" in res.stdout.lower(), node
    # a real start/stop: the recorder, SIGINT -> exit 0 and a closed bag
    rec = tmp_path / "rec"
    p = subprocess.Popen(
        [str(lib / "recorder_node"), "--output", str(rec)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    try:
        deadline = time.monotonic() + 30
        while not list(rec.glob("*.mcap")) and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)
        p.send_signal(signal.SIGINT)
        assert p.wait(20) == 0
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert (rec / "metadata.yaml").is_file()


def _fake_launch_modules() -> dict[str, Any]:
    """Stand-ins for launch / launch_ros that record what the launch file builds."""
    import types

    made: dict[str, Any] = {"nodes": []}

    class Recorder:
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            self.args, self.kwargs = args, kwargs

    class Node(Recorder):
        def __init__(self, **kwargs: Any) -> None:
            super().__init__(**kwargs)
            made["nodes"].append(kwargs)

    class LaunchConfiguration:
        def __init__(self, name: str) -> None:
            self.name = name

        def perform(self, context: dict[str, str]) -> str:
            return context[self.name]

    class FindPackageShare:
        def __init__(self, package: str) -> None:
            pass

        def find(self, package: str) -> str:
            return str(REPO)

    mods = {
        "launch": types.ModuleType("launch"),
        "launch.actions": types.ModuleType("launch.actions"),
        "launch.event_handlers": types.ModuleType("launch.event_handlers"),
        "launch.events": types.ModuleType("launch.events"),
        "launch.substitutions": types.ModuleType("launch.substitutions"),
        "launch_ros": types.ModuleType("launch_ros"),
        "launch_ros.actions": types.ModuleType("launch_ros.actions"),
        "launch_ros.substitutions": types.ModuleType("launch_ros.substitutions"),
    }
    mods["launch"].LaunchDescription = Recorder  # type: ignore[attr-defined]
    for name in ("DeclareLaunchArgument", "EmitEvent", "OpaqueFunction", "RegisterEventHandler"):
        setattr(mods["launch.actions"], name, Recorder)
    mods["launch.event_handlers"].OnProcessExit = Recorder  # type: ignore[attr-defined]
    mods["launch.events"].Shutdown = Recorder  # type: ignore[attr-defined]
    mods["launch.substitutions"].LaunchConfiguration = LaunchConfiguration  # type: ignore[attr-defined]
    mods["launch_ros.actions"].Node = Node  # type: ignore[attr-defined]
    mods["launch_ros.substitutions"].FindPackageShare = FindPackageShare  # type: ignore[attr-defined]
    return {"modules": mods, "made": made}


def _ros_params(argv: list[str]) -> dict[str, str]:
    out = {}
    for a, b in itertools.pairwise(argv):
        if a == "-p":
            k, _, v = b.partition(":=")
            out[k] = v
    return out


def test_launch_file_uses_the_launchers_handshake(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """With stand-ins for launch/launch_ros, the nodes the launch file builds carry the same
    handshake parameters, namespace and /clock remap as the command lines of hev-ecms launch."""
    import importlib.util

    fake = _fake_launch_modules()
    for name, mod in fake["modules"].items():
        monkeypatch.setitem(sys.modules, name, mod)
    for key in (launcher.FASTDDS_PROFILES_ENV, "FASTDDS_DEFAULT_PROFILES_FILE"):
        monkeypatch.delenv(key, raising=False)
    spec = importlib.util.spec_from_file_location(
        "hev_graph_launch", REPO / "launch" / "hev_graph.launch.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.HAVE_LAUNCH
    context = {
        "bag": "b",
        "horizon_s": "60.0",
        "lockstep": "true",
        "rate": "1.0",
        "record": str(tmp_path / "rec"),
        "namespace": "car1",
        "strategy": "",
        "route": "",
    }
    module._graph(context)
    built = {n["name"]: n for n in fake["made"]["nodes"]}
    cli = launcher.node_commands(
        LaunchOptions(bag="b", horizon_s=60.0, namespace="/car1"),
        bag=Path("b"),
        recording=tmp_path / "rec",
    )
    assert set(built) == set(cli) == set(launch_options.ALL_NODES)
    for name, argv in cli.items():
        params = _ros_params(argv)
        lf = built[name]["parameters"][1]
        for key in ("wait_readers", "wait_writers", "ready_nodes"):
            assert str(lf.get(key, "")) == params.get(key, ""), (name, key)
        assert built[name]["namespace"] == "car1" and "__ns:=/car1" in argv
        assert built[name]["remappings"] == [("/clock", "/car1/clock")]
        assert "/clock:=/car1/clock" in argv
        # the same Fast DDS discovery profile as hev-ecms launch gives its processes
        assert built[name]["additional_env"] == {
            launcher.FASTDDS_PROFILES_ENV: launcher.graph_env()[launcher.FASTDDS_PROFILES_ENV]
        }
    # the replay's wait between "every node ready" and the first sample is the launcher's
    replay_argv = cli["replay_node"]
    i = replay_argv.index("--start-delay-s")
    assert float(replay_argv[i + 1]) == launcher.READY_SETTLE_S
    assert built["replay_node"]["parameters"][1]["start_delay_s"] == launcher.READY_SETTLE_S
    # the handshake is not empty: e.g. history's demand publisher waits for ecms, plant, recorder
    assert _ros_params(cli["history_node"])["wait_readers"] == "hev/demand:3,hev/history:2"
    assert _ros_params(cli["replay_node"])["ready_nodes"] == (
        "history_node,predictor_node,ecms_node,plant_node,recorder_node"
    )


def test_the_foxglove_bridge_is_a_consumer_of_every_topic_in_the_handshake(
    tmp_path: Path,
) -> None:
    """``foxglove_port``: the bridge gets a command (through the entry points, with its port and
    the handshake), every publisher waits for one more subscription, the bridge waits for every
    publisher the recorder waits for, and the replay for the bridge's ready report."""
    plain = launcher.node_commands(
        LaunchOptions(bag="b", horizon_s=60.0), bag=Path("b"), recording=tmp_path / "rec"
    )
    fox = launcher.node_commands(
        LaunchOptions(bag="b", horizon_s=60.0, foxglove_port=8799, foxglove_host="0.0.0.0"),
        bag=Path("b"),
        recording=tmp_path / "rec",
    )
    assert set(fox) == {*launch_options.ALL_NODES, "foxglove_bridge"}
    bridge = fox["foxglove_bridge"]
    assert bridge[bridge.index("--port") + 1] == "8799"
    assert bridge[bridge.index("--host") + 1] == "0.0.0.0"
    # hand count: demand -> ecms, plant, recorder, bridge; history -> predictor, recorder, bridge
    assert _ros_params(fox["history_node"])["wait_readers"] == "hev/demand:4,hev/history:3"
    for name in launch_options.ALL_NODES:
        before = dict(
            item.split(":")
            for item in _ros_params(plain[name]).get("wait_readers", "").split(",")
            if item
        )
        after = dict(
            item.split(":")
            for item in _ros_params(fox[name]).get("wait_readers", "").split(",")
            if item
        )
        assert set(after) == set(before), name
        assert all(int(after[t]) == int(before[t]) + 1 for t in before), name
    assert _ros_params(bridge)["wait_writers"] == _ros_params(fox["recorder_node"])["wait_writers"]
    assert _ros_params(fox["replay_node"])["ready_nodes"].split(",")[-1] == "foxglove_bridge"


def test_a_node_subset_keeps_the_whole_graphs_handshake(tmp_path: Path) -> None:
    """Without a recording here (the recorder runs on another host) there is no recorder
    command, and the other nodes still wait for it: the handshake is the whole graph's."""
    opts = LaunchOptions(bag="b", horizon_s=60.0)
    full = launcher.node_commands(opts, bag=Path("b"), recording=tmp_path / "rec")
    part = launcher.node_commands(opts, bag=Path("b"), recording=None)
    assert "recorder_node" not in part
    for name in part:
        assert _ros_params(part[name]) == _ros_params(full[name]), name


def test_a_live_launch_has_no_replay_and_runs_on_the_system_clock(tmp_path: Path) -> None:
    """--live: no replay command and no node waiting for it (the driver is no graph node),
    every node on the system clock, the driver's topics remapped onto the graph's."""
    opts = LaunchOptions(live=True, fix_topic="fix", vel_topic="/receiver/vel", horizon_s=60.0)
    assert opts.selected == (
        "history_node",
        "predictor_node",
        "ecms_node",
        "plant_node",
        "recorder_node",
    )
    assert not opts.partial
    cmds = launcher.node_commands(opts, bag=None, recording=tmp_path / "rec")
    assert set(cmds) == set(opts.selected)
    for name, argv in cmds.items():
        ros = argv[argv.index("--ros-args") :]
        for arg in (
            "use_sim_time:=false",
            "wall_clock:=true",
            "gnss/fix:=fix",
            "gnss/vel:=/receiver/vel",
        ):
            assert arg in ros, (name, arg)
        params = _ros_params(argv)
        assert "replay_node" not in params.get("wait_writers", ""), name
        assert "gnss" not in params.get("wait_writers", ""), name  # nothing waits for a driver
    assert _ros_params(cmds["plant_node"])["wait_readers"] == "hev/battery:1,hev/fuel:2"
    # the vehicle's split does not wait for a prediction; a replay's does (graph == offline)
    assert _ros_params(cmds["ecms_node"])["wait_for_prediction"] == "false"
    assert [n for n in cmds if "wait_for_prediction" in _ros_params(cmds[n])] == ["ecms_node"]
    replayed = launcher.node_commands(LaunchOptions(bag="b"), bag=Path("b"), recording=None)
    assert "wait_for_prediction" not in _ros_params(replayed["ecms_node"])
    plain = launcher.node_commands(LaunchOptions(live=True), bag=None, recording=None)
    assert not any(a.startswith("gnss/") for a in plain["history_node"])  # the graph's names
    for bad, rule in (
        (dict(live=True, bag="b"), "no bag or scenario"),
        (dict(live=True, nodes=["replay_node", "history_node"]), "without replay_node"),
        (dict(live=True, sim_time_log=True), "no sim time"),
        (dict(live=True, fix_topic="bad topic"), "not a ROS topic name"),
        (dict(bag="b", fix_topic="fix"), "--live"),
    ):
        with pytest.raises(ValueError, match=rule):
            LaunchOptions(**bad)  # type: ignore[arg-type]


def test_a_failed_node_shows_where_its_traceback_was_raised(tmp_path: Path) -> None:
    from hev_ecms_ros.supervisor import last_error_lines

    log = tmp_path / "node.log"
    log.write_text(
        "[INFO] [1.0] [replay_node]: start\n"
        "[WARN] [1.1] [replay_node]: sample 3 unanswered\n"
        "Traceback (most recent call last):\n"
        '  File "/x/runtime.py", line 393, in run_node\n'
        "    try_shutdown()\n"
        "    ^^^^^^^^^^^^^^\n"
        "RuntimeError: failed to shutdown\n"
        "[INFO] [1.2] [replay_node]: after\n"
    )
    assert last_error_lines(log) == [
        "Traceback (most recent call last):",
        '  File "/x/runtime.py", line 393, in run_node',
        "    try_shutdown()",
        "RuntimeError: failed to shutdown",
    ]
    assert last_error_lines(log, 1) == ["RuntimeError: failed to shutdown"]
    log.write_text("[INFO] a\n[WARN] [1.1] [n]: b\n[INFO] c\n")
    assert last_error_lines(log) == ["[WARN] [1.1] [n]: b"]


def _blocked_in_teardown(release: Any) -> None:
    release.wait(10.0)


def test_a_stack_dump_in_a_node_log_names_where_each_thread_is(tmp_path: Path) -> None:
    """faulthandler's own dump (what SIGUSR1 writes into a node's log before the launcher's
    SIGTERM) is read back as one line per thread, innermost frame first."""
    import faulthandler
    import threading

    from hev_ecms_ros.supervisor import stack_dump_lines

    log = tmp_path / "plant_node.log"
    assert stack_dump_lines(log) == []  # no log
    release = threading.Event()
    helper = threading.Thread(target=_blocked_in_teardown, args=(release,), daemon=True)
    helper.start()
    try:
        with log.open("w") as fh:
            fh.write("[INFO] [1.0] [plant_node]: ready\n")
            fh.flush()
            faulthandler.dump_traceback(fh, all_threads=True)
            fh.write("[INFO] [2.0] [plant_node]: after the dump\n")
    finally:
        release.set()
        helper.join()
    lines = stack_dump_lines(log)  # 3 frames: Event.wait, Condition.wait, the helper
    assert any(ln.startswith("thread 0x") and "_blocked_in_teardown" in ln for ln in lines), lines
    current = [ln for ln in lines if "(current)" in ln]
    assert len(current) == 1, lines
    assert "test_a_stack_dump_in_a_node_log_names_where_each_thread_is" in current[0], lines
    assert all(ln.count(" < ") == 2 for ln in lines), lines
    assert all(" < " not in ln for ln in stack_dump_lines(log, frames=1))
    log.write_text("[INFO] a\n[WARN] b\n")
    assert stack_dump_lines(log) == []


def _nice_of_threads(pid: int) -> list[int]:
    """The nice value of every thread of ``pid`` (field 19 of /proc/<pid>/task/<tid>/stat)."""
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        stat = (task / "stat").read_text()
        out.append(int(stat[stat.rindex(")") + 2 :].split()[16]))
    return out


def test_a_background_process_and_the_threads_it_starts_later_run_at_the_nice_given(
    tmp_path: Path,
) -> None:
    own = os.getpriority(os.PRIO_PROCESS, 0)
    code = (
        "import threading, time\n"
        "threading.Thread(target=time.sleep, args=(30,), daemon=True).start()\n"
        "print('threads', flush=True)\n"
        "time.sleep(30)\n"
    )
    procs = [
        supervisor.start_process(n, [sys.executable, "-c", code], os.environ, tmp_path, nice=k)
        for n, k in (("low", 7), ("normal", 0))
    ]
    try:
        for p in procs:
            end = time.monotonic() + 30
            while "threads" not in p.log_path.read_text() and time.monotonic() < end:
                time.sleep(0.05)
        low, normal = (_nice_of_threads(p.popen.pid) for p in procs)
        assert len(low) == 2 and set(low) == {min(own + 7, 19)}
        assert set(normal) == {own}
    finally:
        for p in procs:
            p.popen.kill()
            p.popen.wait()


def test_a_live_launch_lowers_the_priority_of_the_nodes_off_the_control_path() -> None:
    assert LaunchOptions(live=True).nice_of_background == launch_options.LIVE_BACKGROUND_NICE > 0
    assert LaunchOptions(bag="b").nice_of_background == 0
    assert LaunchOptions(live=True, background_nice=0).nice_of_background == 0
    assert LaunchOptions(bag="b", background_nice=3).nice_of_background == 3
    assert not {"history_node", "ecms_node"} & set(launch_options.BACKGROUND_NODES)
    for bad, rule in (
        (dict(live=True, background_nice=20), "0..19"),
        (dict(live=True, background_nice=-1), "0..19"),
        (dict(live=True, compose=True, background_nice=5), "one process"),
    ):
        with pytest.raises(ValueError, match=rule):
            LaunchOptions(**bad)  # type: ignore[arg-type]


def _load_launch_file(monkeypatch: pytest.MonkeyPatch) -> tuple[Any, dict[str, Any]]:
    import importlib.util

    fake = _fake_launch_modules()
    for name, mod in fake["modules"].items():
        monkeypatch.setitem(sys.modules, name, mod)
    spec = importlib.util.spec_from_file_location(
        "hev_graph_launch", REPO / "launch" / "hev_graph.launch.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module, fake["made"]


def _effective_cli_params(name: str, argv: list[str]) -> dict[str, Any]:
    """What node ``name`` reads from its command line: the ``-p`` values (YAML, as rcl parses
    them) overridden by its plain options, parsed by the node's own option parser."""
    import importlib

    import yaml

    from hev_ecms_ros.nodes.params import argv_overrides

    specs = importlib.import_module(f"hev_ecms_ros.nodes.{name}").PARAMS
    out: dict[str, Any] = {k: yaml.safe_load(v) for k, v in _ros_params(argv).items()}
    out.update({p.name: p.value for p in argv_overrides(argv, specs, name)})
    return out


def _changed(base: dict[str, Any], other: dict[str, Any]) -> dict[str, Any]:
    return {k: other.get(k) for k in {*base, *other} if base.get(k) != other.get(k)}


@pytest.mark.parametrize(
    ("strategy", "route"),
    [
        ("lookahead", None),
        ("lookahead", "config/routes/pass_santa_cruz_mountains.csv"),
        ("aecms", None),
        ("aecms", "config/routes/descent_sa_calobra.csv"),
        (None, "config/routes/rolling_ragbrai_iowa.csv"),
        ("predictive", None),
    ],
)
def test_launch_file_strategy_and_route_set_what_the_launcher_sets(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, strategy: str | None, route: str | None
) -> None:
    """``strategy:=`` and ``route:=`` of the launch file change, on every node, exactly the
    parameters that ``hev-ecms launch --strategy/--route`` change on the node's command line
    (read by the node's own parser), to the same values: the ecms node's law, the replay's
    route file (resolved) and its ``route_preview`` (the bag's own road for a law that plans
    over a preview and no route file)."""
    monkeypatch.chdir(REPO)
    module, made = _load_launch_file(monkeypatch)
    # a bag on the road of the pass route (a lookahead with that route is checked against it)
    bag = "bags/scenario1_pass"

    def launch_file(strategy: str | None, route: str | None) -> dict[str, dict[str, Any]]:
        made["nodes"].clear()
        module._graph(
            {
                "bag": bag,
                "horizon_s": "60.0",
                "lockstep": "true",
                "rate": "1.0",
                "record": str(tmp_path / "rec"),
                "namespace": "",
                "strategy": strategy or "",
                "route": route or "",
            }
        )
        return {n["name"]: dict(n["parameters"][1]) for n in made["nodes"]}

    def cli(strategy: str | None, route: str | None) -> dict[str, dict[str, Any]]:
        cmds = launcher.node_arguments(
            LaunchOptions(bag=bag, horizon_s=60.0, strategy=strategy, route=route),
            bag=Path(bag),
            recording=tmp_path / "rec",
        )
        return {name: _effective_cli_params(name, argv) for name, argv in cmds.items()}

    lf_base, lf = launch_file(None, None), launch_file(strategy, route)
    cli_base, cl = cli(None, None), cli(strategy, route)
    assert set(lf) == set(cl) == set(launch_options.ALL_NODES)
    changes = {}
    for name in cl:
        want = _changed(cli_base[name], cl[name])
        assert _changed(lf_base[name], lf[name]) == want, name
        changes.update({f"{name}.{k}": v for k, v in want.items()})
    # what the launcher passes, written out by hand (the comparison above is not vacuous)
    hand: dict[str, Any] = {}
    if strategy is not None:
        hand["ecms_node.strategy"] = strategy
    if route is not None:
        hand["replay_node.route"] = str((REPO / route).resolve())
    elif strategy == "lookahead":
        hand["replay_node.route_preview"] = True
    assert changes == hand


def test_launch_file_refuses_what_the_launcher_refuses(monkeypatch: pytest.MonkeyPatch) -> None:
    module, _ = _load_launch_file(monkeypatch)
    context = {
        "bag": "b",
        "horizon_s": "60.0",
        "lockstep": "true",
        "rate": "1.0",
        "record": "",
        "namespace": "",
        "strategy": "nope",
        "route": "",
    }
    with pytest.raises(ValueError, match="--strategy must be one of"):
        module._graph(context)
    with pytest.raises((ValueError, FileNotFoundError), match=r"missing\.csv"):
        module._graph({**context, "strategy": "", "route": "missing.csv"})


def test_launch_and_the_launch_file_print_the_route_check_and_go_on(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A lookahead on bags/scenario1_pass: with the Sa Calobra descent as its route (another
    road) the launch file prints the ``route_check:`` warning and still makes the graph's
    nodes (before: ValueError), with the pass route it prints that the preview follows the
    road; ``launcher.launch`` prints the same line before it starts anything (stopped here
    where it picks the domain, the next step)."""
    monkeypatch.chdir(REPO)
    module, made = _load_launch_file(monkeypatch)
    bag = "bags/scenario1_pass"
    context = {
        "bag": bag,
        "horizon_s": "60.0",
        "lockstep": "true",
        "rate": "1.0",
        "record": "",
        "namespace": "",
        "strategy": "lookahead",
    }
    descent = "config/routes/descent_sa_calobra.csv"
    warning = f"route_check: {descent}: may not be the road driven (the road of {bag}): at km "
    follows = "route_check: the preview follows the road driven (within "
    for route, says in (
        (descent, warning),
        ("config/routes/pass_santa_cruz_mountains.csv", follows),
    ):
        made["nodes"].clear()
        module._graph({**context, "route": route})
        lines = [x for x in capsys.readouterr().out.splitlines() if x.startswith("route_check:")]
        assert len(lines) == 1 and lines[0].startswith(says), lines
        names = {n["name"] for n in made["nodes"]}
        assert names == {"replay_node", *launch_options.PROCESSING_NODES}, names

    class Stop(Exception):
        pass

    def stop(*_: Any, **__: Any) -> Any:
        raise Stop

    monkeypatch.setattr(launcher, "graph_domain", stop)
    options = LaunchOptions(
        bag=bag, strategy="lookahead", route=descent, record=str(tmp_path / "rec")
    )
    with pytest.raises(Stop):
        launcher.launch(options)
    lines = [x for x in capsys.readouterr().out.splitlines() if x.startswith("route_check:")]
    assert len(lines) == 1 and lines[0].startswith(warning), lines


def test_a_recorder_that_recorded_a_foreign_graphs_data_fails_the_run(tmp_path: Path) -> None:
    """The replay finished (0) but the recorder exited 3 (a foreign graph's data taken after the
    replay's last look): the run fails with the launcher's foreign-graph text and the
    recorder's error line; any other nonzero recorder code stays 'did not exit cleanly'."""
    from hev_ecms_ros import graph
    from hev_ecms_ros.launcher import LaunchResult, _explain

    line = (
        "[ERROR] [1.0] [car1.recorder_node]: a foreign graph's data reached /car1/hev/beta at "
        "1970-01-01T00:00:01.000+00:00 (received): a second publisher ..."
    )
    (tmp_path / "recorder_node.log").write_text(f"[INFO] [0.5] [x]: recording\n{line}\n[WARN] w\n")
    codes = {n: 0 for n in graph.PROCESSING_NODES}
    r = LaunchResult(None, None, 0, {**codes, "recorder_node": 3}, log_dir=tmp_path)
    r.nodes = (graph.REPLAY, *graph.PROCESSING_NODES, graph.RECORDER)
    _explain(r)
    assert r.failure == f"a foreign graph joined the domain: {line}"
    assert r.failed_node == "recorder_node" and not r.ok
    other = LaunchResult(None, None, 0, {**codes, "recorder_node": 1}, log_dir=tmp_path)
    _explain(other)
    assert other.failure == "node(s) did not exit cleanly: {'recorder_node': 1}"


def test_a_composed_graphs_exit_code_is_explained_by_what_gives_that_code(tmp_path: Path) -> None:
    """The container's code is the replay's or what stopped a node (nodes/container.py): 3 only
    ever means a foreign graph, with the recorder's line when it was the witness."""
    from hev_ecms_ros import graph
    from hev_ecms_ros.launcher import LaunchResult, _explain

    line = "[ERROR] [1.0] [recorder_node]: a foreign graph's data reached /hev/beta at ..."
    log = tmp_path / f"{graph.CONTAINER}.log"
    log.write_text(f"[INFO] [0.5] [x]: up\n{line}\n[WARN] [1.1] [replay_node]: later\n")
    nodes = (graph.REPLAY, *graph.PROCESSING_NODES, graph.RECORDER)

    def explained(code: int) -> str:
        r = LaunchResult(None, None, code, {graph.CONTAINER: code}, log_dir=tmp_path)
        r.nodes, r.composed = nodes, nodes
        _explain(r)
        assert r.failed_node == graph.CONTAINER and not r.ok
        return str(r.failure)

    assert explained(3) == (
        f"the composed graph exited with code 3 (a foreign graph joined the domain): {line}"
    )
    assert explained(2).startswith(
        "the composed graph exited with code 2 (the replay refused its input, or a node's "
        "parameter is invalid): [WARN] [1.1]"
    )
    assert "(the replay failed (start-up wait, stall or no answer), or a node's callback" in (
        explained(1)
    )
    assert explained(9).startswith("the composed graph exited with code 9 (a node failed)")


def test_the_launch_warns_of_a_route_of_another_road_than_the_bags(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``launcher.check_route`` (run by ``launch`` and the launch file before any process, which
    print its ``route_check:`` line and go on): a lookahead on the flat scenario 1 bag with the
    Sa Calobra descent as its route warns naming the file; on the bag of scenario 1 on that
    route the preview follows the road; a law that plans over no preview is not compared (the
    route is only published)."""
    monkeypatch.chdir(REPO)
    route = "config/routes/descent_sa_calobra.csv"
    flat, descent = Path("bags/scenario1"), Path("bags/scenario1_descent")
    lookahead = LaunchOptions(bag=str(flat), strategy="lookahead", route=route)
    parted = launcher.check_route(lookahead, flat, 1.0)
    assert parted is not None and parted.warning is not None
    assert parted.line.startswith(f"route_check: {route}: may not be the road driven ("), parted
    follows = launcher.check_route(lookahead, descent, 1.0)
    assert follows is not None and follows.warning is None
    assert follows.line.startswith("route_check: the preview follows the road driven (within ")
    aecms = LaunchOptions(bag=str(flat), strategy="aecms", route=route)
    assert launcher.check_route(aecms, flat, 1.0) is None


def test_the_launch_warns_of_a_route_beside_the_bags_road(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``check_route`` compares the bag's fixes with a route that has places: a level route
    100 m north of the level bags/jn1015 (test_route_input's) warns, the one on it follows."""
    from test.commands.test_route_input import _parallel_route

    monkeypatch.chdir(REPO)
    bag = Path("bags/jn1015")
    for north in (0.0, 100.0):
        route = _parallel_route(tmp_path, f"r{north:g}.gpx", north)
        options = LaunchOptions(bag=str(bag), strategy="lookahead", route=route)
        check = launcher.check_route(options, bag, 1.0)
        assert check is not None
        if north == 0.0:
            assert check.warning is None, check.warning
            continue
        assert check.warning is not None and " 100.0 m off the route's line" in check.warning
        assert check.warning.startswith(
            f"{route}: may not be the road driven (the road of bags/jn1015)"
        )
