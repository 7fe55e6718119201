"""ROS_DOMAIN_ID leases: one graph per domain on this machine.

Two graphs on one ROS domain mix their data (duplicate stamps, stalled lock-step). A random id
in 1..100 collided in practice, so a graph (a launch, a test module) *leases* its domain: an
exclusive ``fcntl`` lock on ``<tmp>/hev_ecms_ros_domains/<id>.lock``, held by the process that
starts the graph for as long as the graph runs and released by the kernel when that process
ends, even on SIGKILL. Ids are tried in a random order; a held id is skipped.

A lease is cooperative (other ROS tools do not take it), so a leased id is also *verified*:
every DDS participant of domain d on this host binds the RTPS unicast ports
7400 + 250·d + 10 + 2·p and + 11 + 2·p (participant p = 0, 1, ...; the RTPS default port
mapping, which Fast DDS and Cyclone DDS use), and :func:`participants_on_domain` finds them in
``/proc/net/udp`` and ``/proc/net/udp6`` at once (measured: < 1 ms, where the DDS graph view
needs up to ~3 s to show an existing node). :func:`lease_domain` skips ids with participants;
:func:`check_domain_free` refuses a domain the user chose when one is there. It sees only UDP
participants of this network namespace; the replay's node-list check covers the rest while the
graph runs.

Ids stay in 1..100: Fast DDS derives its ports from the domain (7400 + 250·id + offsets), and
ids above ~101 put them into Linux's ephemeral port range (32768-60999 by default, read from
``/proc/sys/net/ipv4/ip_local_port_range``), where they can clash with outgoing connections;
:func:`max_safe_domain` lowers the bound on a machine whose range starts lower.
"""

from __future__ import annotations

import fcntl
import os
import random
import tempfile
from collections.abc import MutableMapping
from dataclasses import dataclass
from pathlib import Path

DOMAIN_MIN = 1
DOMAIN_MAX = 100
LOCK_DIR_ENV = "HEV_ECMS_DOMAIN_LOCK_DIR"
# RTPS default port mapping: PB + DG·domain + offsets, participant gain 2 (PG)
PORT_BASE = 7400
DOMAIN_GAIN = 250
UNICAST_OFFSET = 10
PORT_RANGE_FILE = "/proc/sys/net/ipv4/ip_local_port_range"
# With a shared domain (a namespace on a domain that has participants), the replay watches the
# node list this long before it plays: DDS discovery shows an existing node within ~3.1 s.
SHARED_DOMAIN_SETTLE_S = 3.5


def domain_port_span(domain_id: int) -> range:
    """The UDP ports the participants of ``domain_id`` bind on this host (unicast, every
    participant index that fits before the next domain)."""
    base = PORT_BASE + DOMAIN_GAIN * int(domain_id)
    return range(base + UNICAST_OFFSET, base + DOMAIN_GAIN)


def bound_udp_ports() -> set[int]:
    """Local ports of every UDP socket of this network namespace (IPv4 and IPv6)."""
    ports: set[int] = set()
    for name in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            lines = Path(name).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if len(fields) > 1 and ":" in fields[1]:
                ports.add(int(fields[1].rsplit(":", 1)[1], 16))
    return ports


def participants_on_domain(domain_id: int, ports: set[int] | None = None) -> list[int]:
    """Participant indexes p of ``domain_id`` with a bound port on this host ([] = none)."""
    bound = bound_udp_ports() if ports is None else ports
    span = domain_port_span(domain_id)
    return sorted({(port - span.start) // 2 for port in bound if port in span})


def max_safe_domain() -> int:
    """The highest domain id whose ports stay below this machine's ephemeral range (at most
    DOMAIN_MAX)."""
    try:
        low = int(Path(PORT_RANGE_FILE).read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return DOMAIN_MAX
    highest = (low - PORT_BASE - DOMAIN_GAIN) // DOMAIN_GAIN
    return max(DOMAIN_MIN, min(DOMAIN_MAX, highest))


class DomainInUse(RuntimeError):
    """A ROS graph this process did not start is on the domain."""


def check_domain_free(domain_id: int) -> None:
    """DomainInUse (naming what was found) when a DDS participant is on ``domain_id``."""
    found = participants_on_domain(domain_id)
    if found:
        span = domain_port_span(domain_id)
        raise DomainInUse(
            f"ROS_DOMAIN_ID={domain_id} is in use on this host: {len(found)} DDS "
            f"participant(s) (index {', '.join(map(str, found))}) bound UDP ports in "
            f"{span.start}..{span.stop - 1}; another ROS graph would mix its data with ours. "
            "Unset ROS_DOMAIN_ID to run on a free leased domain, or stop that graph"
        )


def lock_dir() -> Path:
    """Where the lock files live (``$HEV_ECMS_DOMAIN_LOCK_DIR``, else the system temp dir)."""
    base = os.environ.get(LOCK_DIR_ENV) or os.path.join(
        tempfile.gettempdir(), "hev_ecms_ros_domains"
    )
    path = Path(base)
    path.mkdir(parents=True, exist_ok=True)
    return path


class DomainLease:
    """An exclusive hold on one ROS_DOMAIN_ID for this process (see the module docstring)."""

    def __init__(self, domain_id: int, fd: int) -> None:
        self.domain_id = domain_id
        self._fd: int | None = fd

    @property
    def held(self) -> bool:
        return self._fd is not None

    def release(self) -> None:
        if self._fd is not None:
            try:
                fcntl.flock(self._fd, fcntl.LOCK_UN)
            finally:
                os.close(self._fd)
                self._fd = None

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

    def __del__(self) -> None:
        self.release()


def try_lease(domain_id: int) -> DomainLease | None:
    """Lease ``domain_id`` if no other process on this machine holds it, else None."""
    if not DOMAIN_MIN <= domain_id <= DOMAIN_MAX:
        raise ValueError(f"ROS_DOMAIN_ID: {domain_id} outside {DOMAIN_MIN}..{DOMAIN_MAX}")
    fd = os.open(lock_dir() / f"{domain_id}.lock", os.O_RDWR | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    return DomainLease(domain_id, fd)


def lease_domain(rng: random.Random | None = None, *, verify: bool = True) -> DomainLease:
    """A free domain id in 1..:func:`max_safe_domain`, leased and (``verify``) without a DDS
    participant on this host; RuntimeError if there is none."""
    top = max_safe_domain()
    ids = list(range(DOMAIN_MIN, top + 1))
    (rng or random.SystemRandom()).shuffle(ids)
    busy = 0
    ports = bound_udp_ports() if verify else set()
    for d in ids:
        if verify and participants_on_domain(d, ports):
            busy += 1
            continue
        lease = try_lease(d)
        if lease is None:
            continue
        if verify and participants_on_domain(d):  # something started since the port scan
            lease.release()
            busy += 1
            continue
        return lease
    raise DomainInUse(
        f"no free ROS_DOMAIN_ID in {DOMAIN_MIN}..{top}: every id is leased by another graph on "
        f"this machine (locks in {lock_dir()}) or has DDS participants ({busy})"
    )


@dataclass
class GraphDomain:
    """The domain a graph runs on: its id, the lease this process holds on it (None: a domain
    outside the leased range, or one leased by another process of ours) and how long the replay
    watches the node list before it plays (``SHARED_DOMAIN_SETTLE_S`` on a shared domain)."""

    domain_id: int
    lease: DomainLease | None
    settle_s: float = 0.0

    def release(self) -> None:
        if self.lease is not None:
            self.lease.release()


def graph_domain(env: MutableMapping[str, str], *, namespaced: bool, partial: bool) -> GraphDomain:
    """The domain policy of a launch. With ``ROS_DOMAIN_ID`` in ``env`` (the user's): in a
    namespace the domain may be shared (other graphs in other namespaces; the replay watches
    the node list for ``SHARED_DOMAIN_SETTLE_S`` when participants are there); in the root
    namespace it must be free (:func:`check_domain_free`: DomainInUse) unless the launch
    starts only ``partial``-ly the graph (the rest of it may be on the domain already); an id
    in the leased range is leased too when no other process holds it. Without it: a free
    domain is leased (:func:`lease_domain`) and set in ``env``. The caller releases the lease
    once every process of the graph has stopped. ValueError for an id that is no integer."""
    if env.get("ROS_DOMAIN_ID"):
        try:
            domain_id = int(env["ROS_DOMAIN_ID"])
        except ValueError:
            raise ValueError(f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']!r} is not an integer") from None
        settle = 0.0
        if namespaced:
            settle = SHARED_DOMAIN_SETTLE_S if participants_on_domain(domain_id) else 0.0
        elif not partial:
            check_domain_free(domain_id)
        lease = try_lease(domain_id) if DOMAIN_MIN <= domain_id <= DOMAIN_MAX else None
        return GraphDomain(domain_id, lease, settle)
    lease = lease_domain()
    env["ROS_DOMAIN_ID"] = str(lease.domain_id)
    return GraphDomain(lease.domain_id, lease)
