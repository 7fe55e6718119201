"""Domain leases: a leased ROS_DOMAIN_ID is refused to every other process until released."""

from __future__ import annotations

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
