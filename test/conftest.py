"""Shared fixtures of the ROS tests: an isolated ROS environment per test module and a process
starter that always stops what it started.

Isolation (mandatory for every ROS test): each test module leases its own ROS_DOMAIN_ID in
1..100 (``hev_ecms_ros.domain``: no other graph on this machine, test or launch, holds it while
the module runs) and uses ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST; processes get it through
``ros_env``, in-process rclpy through ``ros_domain``.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parents[1]
VENV_BIN = Path(sys.executable).parent


@pytest.fixture(scope="module")
def ros_env() -> Iterator[dict[str, str]]:
    """Environment for the ROS processes of one test module (leased domain, localhost only)."""
    from hev_ecms_ros.domain import lease_domain
    from hev_ecms_ros.launcher import graph_env

    with lease_domain() as lease:
        env = graph_env(dict(os.environ), domain_id=lease.domain_id)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        env["HEV_ECMS_CONFIG_DIR"] = str(REPO / "config")
        yield env


@pytest.fixture(scope="module")
def ros_domain(ros_env: dict[str, str]) -> Iterator[int]:
    """Put this process on the module's domain (for in-process rclpy); restore afterwards."""
    keys = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")
    old = {k: os.environ.get(k) for k in keys}
    for k in keys:
        os.environ[k] = ros_env[k]
    try:
        yield int(ros_env["ROS_DOMAIN_ID"])
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class Procs:
    """Starts processes (stdout+stderr to a log file) and stops every one of them."""

    def __init__(self, env: dict[str, str], log_dir: Path) -> None:
        self.env = env
        self.log_dir = log_dir
        self.started: list[tuple[subprocess.Popen[bytes], Path]] = []

    def start(self, argv: Sequence[str], name: str | None = None) -> subprocess.Popen[bytes]:
        log = self.log_dir / f"{name or Path(argv[0]).name}_{len(self.started)}.log"
        with log.open("wb") as fh:
            p = subprocess.Popen(
                list(argv),
                env=self.env,
                stdout=fh,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
            )
        self.started.append((p, log))
        return p

    def log(self, p: subprocess.Popen[bytes]) -> str:
        for q, log in self.started:
            if q is p:
                return log.read_text(errors="replace")
        return ""

    def stop_all(self) -> None:
        for p, _ in self.started:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p, _ in self.started:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


@pytest.fixture
def procs(ros_env: dict[str, str], tmp_path: Path) -> Iterator[Procs]:
    pr = Procs(ros_env, tmp_path)
    try:
        yield pr
    finally:
        pr.stop_all()


def node_cmd(node: str) -> list[str]:
    """The console script of a node in this venv."""
    return [str(VENV_BIN / node)]


def short_cycle(n: int = 60, seed: int = 3) -> Any:
    """A small hand-made cycle (speed ramps, a stop) on a seeded random road."""
    import numpy as np

    from hev_ecms_ros.core import cycles

    t = np.arange(n, dtype=float)
    v = np.clip(8.0 * np.sin(np.pi * t / (n - 1)) ** 2 + 0.0, 0.0, None)
    v[n // 2 : n // 2 + 3] = 0.0
    v[0] = 0.0
    base = cycles.DriveCycle("short", t, v)
    return cycles.random_slope_road(base, seed)


@pytest.fixture(scope="module")
def short_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from hev_ecms_ros.bag.gnss import write_gnss_bag

    return write_gnss_bag(short_cycle(), tmp_path_factory.mktemp("bag") / "short")


Starter = Callable[..., subprocess.Popen[bytes]]


def run_cli(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    """``hev-ecms ARGS`` of this checkout (text output captured, 120 s at most)."""
    return subprocess.run(
        [sys.executable, "-m", "hev_ecms_ros.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=REPO,
        env=env,
    )


# The fixtures every test that starts ROS 2 processes or an in-process rclpy graph goes through
# (the isolation above is mandatory for them): such a test is marked ``ros`` even where its
# module does not say so, so that ``-m "not ros"`` (``make unit-fast``) starts no ROS process.
ROS_FIXTURES = frozenset({"ros_env", "ros_domain", "ctx", "procs"})


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if ROS_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.ros)
