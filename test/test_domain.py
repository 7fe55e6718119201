"""Domain leases: a leased ROS_DOMAIN_ID is refused to every other process until released."""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

import pytest

from hev_ecms_ros import domain


@pytest.fixture
def lock_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv(domain.LOCK_DIR_ENV, str(tmp_path))
    return tmp_path


def _other_process_can_lease(domain_id: int, lock_dir: Path) -> bool:
    code = (
        "import sys; from hev_ecms_ros import domain; "
        f"sys.exit(0 if domain.try_lease({domain_id}) else 3)"
    )
    env = {"PATH": "/usr/bin:/bin", domain.LOCK_DIR_ENV: str(lock_dir)}
    env["PYTHONPATH"] = str(Path(__file__).resolve().parents[1])
    return subprocess.run([sys.executable, "-c", code], env=env).returncode == 0


def test_leased_domain_is_refused_to_another_process(lock_dir: Path) -> None:
    lease = domain.lease_domain()
    assert domain.DOMAIN_MIN <= lease.domain_id <= domain.DOMAIN_MAX
    assert not _other_process_can_lease(lease.domain_id, lock_dir)
    lease.release()
    assert _other_process_can_lease(lease.domain_id, lock_dir)


def test_every_lease_is_a_different_domain_and_exhaustion_is_an_error(lock_dir: Path) -> None:
    n = domain.max_safe_domain() - domain.DOMAIN_MIN + 1
    held = [domain.lease_domain(verify=False) for _ in range(n)]
    assert len({h.domain_id for h in held}) == len(held)
    with pytest.raises(RuntimeError, match="no free ROS_DOMAIN_ID"):
        domain.lease_domain(verify=False)
    for h in held:
        h.release()


def test_out_of_range_domain_is_rejected(lock_dir: Path) -> None:
    with pytest.raises(ValueError, match="outside"):
        domain.try_lease(150)


def _bind_participant_port(domain_id: int) -> socket.socket:
    """A UDP socket on the first unicast port of ``domain_id``: what a DDS participant of that
    domain binds on this host (RTPS default port mapping)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", domain.domain_port_span(domain_id).start))
    return sock


def test_graph_domain_leases_one_when_none_is_set(lock_dir: Path) -> None:
    env: dict[str, str] = {}
    chosen = domain.graph_domain(env, namespaced=False, partial=False)
    try:
        assert env["ROS_DOMAIN_ID"] == str(chosen.domain_id)
        assert chosen.lease is not None and chosen.settle_s == 0.0
        assert not _other_process_can_lease(chosen.domain_id, lock_dir)
    finally:
        chosen.release()
    assert _other_process_can_lease(chosen.domain_id, lock_dir)


def test_graph_domain_of_the_user_follows_the_namespace_and_the_node_subset(
    lock_dir: Path,
) -> None:
    free = domain.lease_domain()
    d = free.domain_id
    free.release()
    sock = _bind_participant_port(d)  # another graph's participant is on the domain
    try:
        env = {"ROS_DOMAIN_ID": str(d)}
        with pytest.raises(domain.DomainInUse, match=f"ROS_DOMAIN_ID={d} is in use"):
            domain.graph_domain(dict(env), namespaced=False, partial=False)
        shared = domain.graph_domain(dict(env), namespaced=True, partial=False)
        assert shared.settle_s == domain.SHARED_DOMAIN_SETTLE_S and shared.domain_id == d
        shared.release()
        part = domain.graph_domain(dict(env), namespaced=False, partial=True)
        assert part.settle_s == 0.0 and part.lease is not None
        part.release()
    finally:
        sock.close()
    alone = domain.graph_domain({"ROS_DOMAIN_ID": str(d)}, namespaced=True, partial=False)
    assert alone.settle_s == 0.0  # nobody there: no node-list watch
    alone.release()
    outside = domain.graph_domain({"ROS_DOMAIN_ID": "150"}, namespaced=True, partial=False)
    assert outside.domain_id == 150 and outside.lease is None  # outside 1..100: not leased
    with pytest.raises(ValueError, match="ROS_DOMAIN_ID='x1' is not an integer"):
        domain.graph_domain({"ROS_DOMAIN_ID": "x1"}, namespaced=False, partial=False)
