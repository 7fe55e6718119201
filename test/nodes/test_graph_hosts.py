"""The graph across hosts (README "The graph on two machines"): two network namespaces joined
by a veth pair stand for two computers. "Host A" runs the predictor and ECMS nodes
(``hev-ecms launch --nodes predictor_node,ecms_node``), "host B" history, plant, replay and
recorder; discovery is opened to their subnet (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET,
ROS_STATIC_PEERS = the other address) and Fast DDS uses UDPv4 only (no shared memory: the data
must cross the veth). The lock-step result must equal a single-host run of the same bag, sample
for sample and bit for bit.

Needs root and ``ip netns`` (iproute2); skipped with the reason otherwise. The namespaces are
deleted in every case (which also removes the veth pair). The ROS_DOMAIN_ID is the module's
leased one; the single-host run uses ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, and the
namespaces see nothing of this host's other graphs (and vice versa).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("rclpy")
pytestmark = [pytest.mark.ros, pytest.mark.slow]

N_SAMPLES = 120
HORIZON_S = 60.0
HOST_A_NODES = "predictor_node,ecms_node"
HOST_B_NODES = ("history_node", "plant_node", "replay_node", "recorder_node")
COMPARED = ("/hev/beta", "/hev/torque_split", "/hev/gear", "/hev/battery", "/hev/fuel")
PER_SAMPLE = ("/gnss/fix", "/gnss/vel", "/hev/demand", *COMPARED)


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check, timeout=30)


@pytest.fixture(scope="module")
def netns() -> Iterator[dict[str, str]]:
    """Namespaces A and B, veth A <-> B on 10.77.<k>.0/24; deleted afterwards."""
    if os.geteuid() != 0:
        pytest.skip("needs root (ip netns add)")
    if shutil.which("ip") is None:
        pytest.skip("needs iproute2 (`ip`); apt package iproute2")
    tag = f"{os.getpid() % 100000}"
    a, b = f"hevA{tag}", f"hevB{tag}"  # <= 15 characters (interface and namespace names)
    va, vb = f"hva{tag}", f"hvb{tag}"
    k = 20 + os.getpid() % 200
    addr_a, addr_b = f"10.77.{k}.1", f"10.77.{k}.2"
    probe = _ip("netns", "add", a, check=False)
    if probe.returncode != 0:
        pytest.skip(f"ip netns add failed: {probe.stderr.strip()}")
    try:
        _ip("netns", "add", b)
        _ip("link", "add", va, "type", "veth", "peer", "name", vb)
        _ip("link", "set", va, "netns", a)
        _ip("link", "set", vb, "netns", b)
        for ns, dev, addr in ((a, va, addr_a), (b, vb, addr_b)):
            _ip("-n", ns, "addr", "add", f"{addr}/24", "dev", dev)
            _ip("-n", ns, "link", "set", dev, "up")
            _ip("-n", ns, "link", "set", "lo", "up")
        yield {"a": a, "b": b, "va": va, "vb": vb, "addr_a": addr_a, "addr_b": addr_b}
    finally:
        for ns in (a, b):
            _ip("netns", "del", ns, check=False)
        left = _ip("netns", "list", check=False).stdout
        assert a not in left and b not in left, f"namespaces left behind: {left}"


def _tx_bytes(ns: str, dev: str) -> int:
    out = subprocess.run(
        ["ip", "netns", "exec", ns, "cat", f"/sys/class/net/{dev}/statistics/tx_bytes"],
        capture_output=True,
        text=True,
        check=True,
        timeout=30,
    )
    return int(out.stdout.strip())


def _read(path: Path) -> dict[str, list[Any]]:
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    got: dict[str, list[Any]] = {}
    with Reader(path) as reader:
        for c, _, raw in reader.messages():
            if c.topic in PER_SAMPLE:
                got.setdefault(c.topic, []).append(store.deserialize_cdr(raw, c.msgtype))
    return got


def _values(topic: str, msg: Any) -> Any:
    if topic == "/hev/torque_split":
        return (msg.header.stamp.sec, msg.header.stamp.nanosec, list(msg.effort))
    if topic == "/hev/battery":
        return (msg.header.stamp.sec, msg.header.stamp.nanosec, float(msg.percentage))
    if topic == "/hev/beta":
        return float(msg.data)
    return list(msg.data)


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from hev_ecms_ros.bag.gnss import bag_cycle, write_gnss_bag

    return write_gnss_bag(
        bag_cycle("scenario1").window(0, N_SAMPLES), tmp_path_factory.mktemp("bag") / "s1"
    )


@pytest.fixture(scope="module")
def single_host(ros_env: dict[str, str], bag: Path, tmp_path_factory: pytest.TempPathFactory):
    from hev_ecms_ros.launch_options import LaunchOptions
    from hev_ecms_ros.launcher import launch

    tmp = tmp_path_factory.mktemp("single")
    result = launch(
        LaunchOptions(
            bag=bag,
            horizon_s=HORIZON_S,
            record=tmp / "rec",
            env=ros_env,
            log_dir=tmp / "logs",
            run_timeout_s=180.0,
        )
    )
    assert result.ok, f"single-host run failed: {result.returncodes} (logs {tmp / 'logs'})"
    return _read(tmp / "rec")


def _launch_in(ns: str, argv: list[str], env: dict[str, str], log: Path) -> subprocess.Popen[bytes]:
    with log.open("wb") as fh:
        return subprocess.Popen(
            ["ip", "netns", "exec", ns, sys.executable, *argv],
            env=env,
            stdout=fh,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
        )


def _stop(p: subprocess.Popen[bytes], timeout_s: float = 30.0) -> int:
    if p.poll() is None:
        p.send_signal(signal.SIGINT)
    try:
        return p.wait(timeout_s)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()
        return -9


@pytest.fixture(scope="module")
def two_hosts(
    ros_env: dict[str, str],
    netns: dict[str, str],
    bag: Path,
    tmp_path_factory: pytest.TempPathFactory,
) -> dict[str, Any]:
    tmp = tmp_path_factory.mktemp("hosts")
    base = dict(ros_env)
    base["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    base["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"
    env_a = {**base, "ROS_STATIC_PEERS": netns["addr_b"]}
    env_b = {**base, "ROS_STATIC_PEERS": netns["addr_a"]}
    # host A: the CLI, only the predictor and the ECMS node; it runs until SIGINT
    host_a = _launch_in(
        netns["a"],
        [
            *("-m", "hev_ecms_ros.cli", "launch", "--bag", str(bag)),
            *("--horizon", str(HORIZON_S), "--nodes", HOST_A_NODES),
            *("--log-dir", str(tmp / "logs_a")),
        ],
        env_a,
        tmp / "host_a.log",
    )
    # host B: the rest (the handshake covers host A's nodes: the replay plays once they and
    # every endpoint across the veth matched)
    script = (
        "import sys\n"
        "from hev_ecms_ros.launch_options import LaunchOptions\n"
        "from hev_ecms_ros.launcher import launch\n"
        f"r = launch(LaunchOptions(bag={str(bag)!r}, horizon_s={HORIZON_S},"
        f" record={str(tmp / 'rec')!r}, log_dir={str(tmp / 'logs_b')!r},"
        f" nodes={HOST_B_NODES!r}, run_timeout_s=180.0))\n"
        "print('returncodes', r.returncodes, flush=True)\n"
        "sys.exit(0 if r.ok else 1)\n"
    )
    tx0 = _tx_bytes(netns["b"], netns["vb"])
    host_b = _launch_in(netns["b"], ["-c", script], env_b, tmp / "host_b.log")
    try:
        rc_b = host_b.wait(240)
    except subprocess.TimeoutExpired:
        rc_b = _stop(host_b)
    finally:
        rc_a = _stop(host_a)
    tx = _tx_bytes(netns["b"], netns["vb"]) - tx0
    logs = {p.name: p.read_text(errors="replace")[-1500:] for p in tmp.rglob("*.log")}
    assert rc_b == 0, f"host B failed (rc {rc_b}): {logs}"
    assert rc_a == 0, f"host A failed (rc {rc_a}): {logs}"
    return {"rec": _read(tmp / "rec"), "tx_bytes": tx, "logs": logs}


def test_two_hosts_reproduce_the_single_host_run(
    single_host: dict[str, list[Any]], two_hosts: dict[str, Any]
) -> None:
    rec = two_hosts["rec"]
    for topic in PER_SAMPLE:
        assert len(single_host[topic]) == N_SAMPLES, topic
        assert len(rec.get(topic, [])) == N_SAMPLES, topic
    for topic in COMPARED:
        mine = [_values(topic, m) for m in rec[topic]]
        ref = [_values(topic, m) for m in single_host[topic]]
        assert mine == ref, topic  # bit for bit (float equality)
    # the run did something: the SoC moved and the engine ran
    soc = [m.data[3] for m in rec["/hev/fuel"]]
    assert soc[0] != soc[-1]
    assert any(m.effort[0] > 0.0 for m in rec["/hev/torque_split"])


def test_the_data_crossed_the_veth(two_hosts: dict[str, Any]) -> None:
    """β and the splits (host A) reached the recorder (host B) over the veth, not a shortcut:
    host B sent at least the GNSS, demand and SoC samples host A needs (well over 100 B each)."""
    assert two_hosts["tx_bytes"] > 100 * N_SAMPLES
    host_a = two_hosts["logs"].get("host_a.log", "")
    assert "exit codes: predictor_node=0, ecms_node=0" in host_a


def test_launch_checks_the_node_subset(bag: Path, tmp_path: Path) -> None:
    """``--nodes``: unknown names and a recording without the recorder are refused before
    anything starts."""
    from hev_ecms_ros.launch_options import LaunchOptions

    with pytest.raises(ValueError, match="unknown node"):
        LaunchOptions(
            bag=bag, nodes=["ecms_node", "bogus"], log_dir=tmp_path, record=tmp_path / "r"
        )
    with pytest.raises(ValueError, match="needs recorder_node"):
        LaunchOptions(bag=bag, nodes=["ecms_node"], log_dir=tmp_path, record=tmp_path / "r")
    assert not (tmp_path / "r").exists()
