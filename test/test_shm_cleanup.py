"""The launcher's clean-up of Fast DDS shared-memory segments left by processes that ended
without rclpy's teardown (``supervisor.remove_stale_shm_segments``), on a directory the test
makes: a segment is removed only when no process holds its ``_el`` lock and it is old enough;
then the same rule on the real /dev/shm against a live rclpy participant and after its
``os._exit`` (its own segment goes; a port's segment another live process holds stays)."""

from __future__ import annotations

import fcntl
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hev_ecms_ros.domain import lease_domain
from hev_ecms_ros.launcher import graph_env
from hev_ecms_ros.supervisor import remove_stale_shm_segments


def _segment(d: Path, name: str, age_s: float) -> tuple[Path, Path]:
    seg, lock = d / name, d / f"{name}_el"
    seg.write_bytes(b"\0" * 64)
    lock.touch()
    t = time.time() - age_s
    os.utime(lock, (t, t))
    return seg, lock


def _age(locks: list[Path], by_s: float = 60.0) -> None:
    t = time.time() - by_s
    for lock in locks:
        os.utime(lock, (t, t))


def test_only_old_unlocked_segments_are_removed(tmp_path: Path) -> None:
    dead = _segment(tmp_path, "fastrtps_00aa", 60.0)
    young = _segment(tmp_path, "fastrtps_00bb", 1.0)
    held = _segment(tmp_path, "fastrtps_00cc", 60.0)
    other = tmp_path / "not_fastdds_el"
    other.touch()
    os.utime(other, (0, 0))
    fd = os.open(held[1], os.O_RDWR)
    fcntl.flock(fd, fcntl.LOCK_EX)  # a live owner
    try:
        # the lock is taken by this process; flock locks of one open file description are not
        # shared with another open() of the same file in the same process, so the rule sees it
        assert remove_stale_shm_segments(tmp_path, min_age_s=10.0) == 1
    finally:
        os.close(fd)
    assert not dead[0].exists() and not dead[1].exists()
    assert all(p.exists() for p in (*young, *held, other))
    assert remove_stale_shm_segments(tmp_path / "missing") == 0


@pytest.mark.ros
def test_a_live_participants_segment_stays_and_a_dead_ones_goes() -> None:
    pytest.importorskip("rclpy")
    shm = Path("/dev/shm")
    if not shm.is_dir():
        pytest.skip("no /dev/shm")
    before = set(shm.glob("fastrtps_*_el"))
    code = (
        "import os, time, rclpy; from std_msgs.msg import String; rclpy.init(); "
        "n = rclpy.create_node('shm_probe'); n.create_publisher(String, 'shm_probe', 1); "
        "print('up', flush=True); time.sleep(30); os._exit(0)"
    )
    with lease_domain() as lease:  # a verified-free domain, discovery on this host only
        env = graph_env(dict(os.environ), domain_id=lease.domain_id)
        p = subprocess.Popen(
            [sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, env=env
        )
        try:
            assert p.stdout is not None and p.stdout.readline().strip() == "up"
            mine = sorted(set(shm.glob("fastrtps_*_el")) - before)
            assert mine, "the participant made no shared-memory segment"
            _age(mine)  # old enough for the rule: only the lock decides
            remove_stale_shm_segments(shm)
            assert all(lock.exists() for lock in mine)  # held by the live process
        finally:
            p.kill()
            p.wait()
    # a port's segment (fastrtps_port<N>) is shared by every participant on this host that uses
    # the port: one a graph of another test still holds stays, by the same rule
    others = _open_elsewhere(mine)
    _age(mine)
    remove_stale_shm_segments(shm)
    gone = [lock for lock in mine if lock not in others]
    assert gone, f"every segment of the probe is held by another process: {mine}"
    assert not any(lock.exists() for lock in gone)
    assert not any(lock.with_name(lock.name.removesuffix("_el")).exists() for lock in gone)


def _open_elsewhere(locks: list[Path]) -> set[Path]:
    """The ``locks`` some live process other than this one has open (``/proc/<pid>/fd``)."""
    wanted = {str(lock): lock for lock in locks}
    held: set[Path] = set()
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit() or int(proc.name) == os.getpid():
            continue
        try:
            fds = list((proc / "fd").iterdir())
        except OSError:  # gone, or not ours to read
            continue
        for fd in fds:
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target in wanted:
                held.add(wanted[target])
    return held
