"""Node-graph benchmark: lock-step real-time factor, per-sample latency, CPU per node, timed
replay at --rate 100 without loss. Ratios against the offline run measured in the same run.

* baseline: ``run_scenario(cycle, pt, "predictive", per_sample=True)`` (the same core calls in
  one process) and the vectorised ``per_sample=False`` run, on the cycle the bag describes;
* lock-step scenario 1 (H = 900 s) through the launcher: wall time of the whole launch and of
  the replay alone (first to last GNSS message in the recording), as real-time factors
  (3600 s of driving / wall s; goal >= 300x, docs/results.md "Speed");
* end-to-end latency per sample, /gnss/vel -> /hev/battery, from the recorder's receive times
  of the two messages of each sample (same clock): p50 / p99 over all samples and over the
  samples without a β update;
* CPU per node: user+system seconds of every node process, sampled from /proc/<pid>/stat
  while the graph runs (last sample before the process ends);
* timed replay of the NEDC bag at --rate 100 (a speed goal, docs/results.md): every GNSS
  sample must come out as a demand, a split, a battery and a fuel message (counts from the
  recording);
* the lock-step launch's start-up and shutdown per node and phase, from the nodes' start-up
  trace (``HEV_ECMS_STARTUP_TRACE``, hev_ecms_ros.nodes.entry): process created, imports done,
  rclpy initialised, node built, every endpoint matched (ready); the replay's graph ready and
  first sample; at the end the stop signal, the end of the spin loop, the process's exit.

Nothing is asserted on time; the figures are printed.
"""

from __future__ import annotations

import os
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from hev_ecms_ros import topics
from hev_ecms_ros.launch_options import ALL_NODES as NODES

TIMED_RATE = 100.0  # the goal: a timed replay at --rate 100 loses nothing


class CpuSampler(threading.Thread):
    """Samples user+system CPU time of this process's children (the node processes).

    Every ``period_s`` it reads the stat file of each child it knows; it looks for new children
    (a scan of /proc) only every ``scan_period_s``, and at every tick until it has found one per
    node. The scan costs ~1.6 ms of CPU on this machine (all of /proc), a burst that competes
    with the graph it measures; reading the children's files alone costs a fraction of that."""

    def __init__(self, period_s: float = 0.25, scan_period_s: float = 2.0) -> None:
        super().__init__(daemon=True)
        self.period = period_s
        self.scan_period = scan_period_s
        self.cpu: dict[int, tuple[str, float]] = {}
        self.stop = threading.Event()
        self.tick = os.sysconf("SC_CLK_TCK")

    def _read(self, d: Path, me: int) -> None:
        """Record the CPU time of /proc/<pid> ``d`` if it is a child of ``me``."""
        try:
            stat = (d / "stat").read_text()
            fields = stat[stat.rindex(")") + 2 :].split()
            if int(fields[1]) != me:  # ppid
                return
            pid = int(d.name)
            # an exited, not yet reaped process has an empty cmdline: keep its name
            known = self.cpu.get(pid, ("?", 0.0))[0]
            if known == "?":
                cmd = (d / "cmdline").read_bytes().decode(errors="replace")
                known = next((n for n in NODES if n in cmd), known)
            cpu = (int(fields[11]) + int(fields[12])) / self.tick
            self.cpu[pid] = (known, cpu)
        except (OSError, ValueError, IndexError):
            return

    def run(self) -> None:
        me = os.getpid()
        next_scan = 0.0
        while not self.stop.is_set():
            now = time.monotonic()
            named = {name for name, _ in self.cpu.values()}
            if now >= next_scan or not named >= set(NODES):
                next_scan = now + self.scan_period
                dirs = [d for d in Path("/proc").iterdir() if d.name.isdigit()]
            else:
                dirs = [Path(f"/proc/{pid}") for pid in self.cpu]
            for d in dirs:
                self._read(d, me)
            self.stop.wait(self.period)

    def per_node(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for name, cpu in self.cpu.values():
            out[name] = out.get(name, 0.0) + cpu
        return out


def _log_times(path: Path) -> dict[str, list[tuple[int, int]]]:
    """topic -> [(header stamp ns, log time ns)] for the per-sample topics."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    out: dict[str, list[tuple[int, int]]] = {}
    with Reader(path) as reader:
        conns = [c for c in reader.connections if c.topic in ("/gnss/vel", "/hev/battery")]
        for c, t, raw in reader.messages(conns):
            m: Any = store.deserialize_cdr(raw, c.msgtype)
            ns = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
            out.setdefault(c.topic, []).append((ns, t))
    return out


# The latency chain per sample, hop by hop: (node, the topic it takes, the topic it publishes).
CHAIN = (
    ("history", "/gnss/vel", "/hev/demand"),
    ("ecms", "/hev/demand", "/hev/torque_split"),
    ("plant", "/hev/torque_split", "/hev/battery"),
)


def _send_receive(path: Path) -> dict[str, dict[int, tuple[int, int]]]:
    """topic -> {sample stamp in ms: (send ns, receive ns)} for the topics of :data:`CHAIN`: the
    publisher's source time and the recorder's receive time as recorded (rosbag2 send and
    receive timestamps, read by hev_ecms_ros.bag.reader; the sample's stamp decoded by
    rosbags). The stamp is rounded to ms: /hev/demand carries it as float64 seconds."""
    from rosbags.typesys import Stores, get_typestore

    from hev_ecms_ros.bag.reader import BagReader

    store = get_typestore(Stores.ROS2_JAZZY)
    wanted = {t for _, a, b in CHAIN for t in (a, b)}
    out: dict[str, dict[int, tuple[int, int]]] = {t: {} for t in wanted}
    for m in BagReader(path).messages(sorted(wanted)):
        msg: Any = store.deserialize_cdr(m.data, m.type)
        if m.topic == "/hev/demand":
            key = round(float(msg.data[0]) * 1e3)
        else:
            key = round((msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec) * 1e-6)
        out[m.topic][key] = (m.publish_time_ns, m.log_time_ns)
    return out


def _print_hops(path: Path) -> None:
    """The latency split by hop (added to the end-to-end figure above, which it does not
    replace): each node's share from the send of its input to the send of its output (delivery
    to it, its callback, up to its publish call), the deliveries to the recorder at both ends,
    and the end-to-end latency on the publishers' clocks alone (no recorder receipt in it)."""
    sr = _send_receive(path)
    first, last = CHAIN[0][1], CHAIN[-1][2]
    keys = sorted(set.intersection(*(set(v) for v in sr.values())))
    if not keys:
        return
    send = {t: np.array([sr[t][k][0] for k in keys]) for t in sr}
    recv = {t: np.array([sr[t][k][1] for k in keys]) for t in sr}
    rows = [(f"{first} send -> recorder receive", recv[first] - send[first])]
    rows += [(f"{node}: {a} send -> {b} send", send[b] - send[a]) for node, a, b in CHAIN]
    rows.append((f"{last} send -> recorder receive", recv[last] - send[last]))
    rows.append((f"{first} send -> {last} send (publishers only)", send[last] - send[first]))
    print(
        f"  per hop over {len(keys)} samples (send: publisher's source time; receive: recorder's)"
    )
    for label, ns in rows:
        a = ns * 1e-6
        print(
            f"    {label:54s} p50 {np.percentile(a, 50):5.2f}, p99 {np.percentile(a, 99):5.2f}, "
            f"max {a.max():6.1f} ms"
        )


def _counts(path: Path) -> dict[str, int]:
    from rosbags.rosbag2 import Reader

    with Reader(path) as reader:
        return {c.topic: c.msgcount for c in reader.connections}


def _loss_line(path: Path, n: int, clock: bool = False) -> str:
    """Whether the recording at ``path`` holds ``n`` messages of every per-sample topic (with
    ``clock``, the lock-step replay's, also at least ``n`` of /clock, one per sample): "no
    message lost" or the shortfall per topic."""
    counts = _counts(path) if path.exists() else {}
    want = [t.name for t in topics.PER_SAMPLE]
    lost = {t: n - counts.get(t, 0) for t in want if counts.get(t, 0) != n}
    if clock and counts.get(topics.CLOCK.name, 0) < n:
        lost[topics.CLOCK.name] = n - counts.get(topics.CLOCK.name, 0)
    return "no message lost" if not lost else f"LOST {lost}"


START_PHASES = ("exec", "imported", "rclpy_init", "node_built", "ready")
STOP_PHASES = ("signal", "stopping", "exit")


def _trace(log: Path) -> dict[str, float]:
    """phase -> epoch s of its first ``startup-trace:`` line in a node log."""
    out: dict[str, float] = {}
    try:
        text = log.read_text(errors="replace")
    except OSError:
        return out
    for line in text.splitlines():
        if line.startswith("startup-trace: "):
            parts = line.split()
            out.setdefault(parts[1], float(parts[2]))
    return out


def _print_phases(logs: Path, start_s: float, end_s: float) -> None:
    """Per node, the start-up phases (s after ``start_s``) and the stop phases (s after
    ``end_s``, the last /hev/battery recorded)."""
    traces = {n: _trace(logs / f"{n}.log") for n in NODES}
    head = "".join(f"{p:>11s}" for p in START_PHASES)
    print(f"  start-up per node, s after launch() was called:  {head}")
    for n, tr in traces.items():
        cells = "".join(
            f"{tr[p] - start_s:11.2f}" if p in tr else f"{'-':>11s}" for p in START_PHASES
        )
        print(f"    {n:46s}{cells}")
    replay = traces.get("replay_node", {})
    if "graph_ready" in replay and "playing" in replay:
        print(
            f"    replay: graph ready {replay['graph_ready'] - start_s:.2f} s, first sample "
            f"{replay['playing'] - start_s:.2f} s"
        )
    head = "".join(f"{p:>11s}" for p in STOP_PHASES)
    print(f"  shutdown per node, s after the last /hev/battery: {head}")
    for n, tr in traces.items():
        phases = ("done", "stopping", "exit") if n == "replay_node" else STOP_PHASES
        cells = "".join(f"{tr[p] - end_s:11.2f}" if p in tr else f"{'-':>11s}" for p in phases)
        print(
            f"    {n:46s}{cells}" + ("  (signal: its own end, done)" if n == "replay_node" else "")
        )


def _env(domain_id: int) -> dict[str, str]:
    """The graph's environment on the leased domain, discovery on this machine only."""
    from hev_ecms_ros.launcher import graph_env

    env = graph_env(dict(os.environ), domain_id=domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return env


def main() -> None:
    from hev_ecms_ros.domain import lease_domain

    # one leased ROS_DOMAIN_ID for both graph runs: no other graph on this machine shares it
    with lease_domain() as lease:
        run(lease.domain_id)


def run(domain_id: int) -> None:
    from hev_ecms_ros.bag.gnss import bag_cycle, cycle_from_gnss_bag, write_gnss_bag
    from hev_ecms_ros.core.powertrain import Powertrain
    from hev_ecms_ros.core.scenario.run import run_scenario
    from hev_ecms_ros.launch_options import LaunchOptions
    from hev_ecms_ros.launcher import launch

    tmp = Path(tempfile.mkdtemp(prefix="bench_graph_"))
    bag = write_gnss_bag(bag_cycle("scenario1"), tmp / "scenario1")
    cycle = cycle_from_gnss_bag(bag)
    drive_s = cycle.duration

    t = time.perf_counter()
    run_scenario(cycle, Powertrain(), "predictive", horizon_s=900.0, per_sample=True)
    t_offline = time.perf_counter() - t
    t = time.perf_counter()
    run_scenario(cycle, Powertrain(), "predictive", horizon_s=900.0, per_sample=False)
    t_vector = time.perf_counter() - t
    print(
        f"offline predictive scenario 1 (per sample, baseline): {t_offline:7.2f} s  "
        f"({drive_s / t_offline:6.0f}x real time)"
    )
    print(
        f"offline predictive scenario 1 (vectorised):           {t_vector:7.2f} s  "
        f"({drive_s / t_vector:6.0f}x real time)"
    )

    sampler = CpuSampler()
    sampler.start()
    rec = tmp / "lockstep"
    launch_start_ns = time.time_ns()
    res = launch(
        LaunchOptions(
            bag=bag,
            horizon_s=900.0,
            lockstep=True,
            record=rec,
            env={**_env(domain_id), "HEV_ECMS_STARTUP_TRACE": "1"},
            log_dir=tmp / "logs_lockstep",
            node_args={"replay_node": ["--lockstep-timeout-s", "300"]},
        )
    )
    launch_end_ns = time.time_ns()
    sampler.stop.set()
    sampler.join()
    if not res.ok:
        print(f"lock-step run FAILED: {res.returncodes} (logs {tmp / 'logs_lockstep'})")
        return
    lt = _log_times(rec)
    vel = dict(lt["/gnss/vel"])
    bat = dict(lt["/hev/battery"])
    stamps = sorted(set(vel) & set(bat))
    replay_s = (max(bat.values()) - min(vel.values())) * 1e-9
    lat = np.array([(bat[s] - vel[s]) * 1e-6 for s in stamps])  # ms
    k = np.arange(len(stamps))
    plain = lat[k % 900 != 0]
    print(
        f"lock-step graph, whole launch:  {res.wall_time_s:7.2f} s  "
        f"({drive_s / res.wall_time_s:6.0f}x real time, goal >= 300x; "
        f"{res.wall_time_s / t_offline:.2f}x the offline per-sample run)"
    )
    print(
        f"lock-step graph, replay only:   {replay_s:7.2f} s  "
        f"({drive_s / replay_s:6.0f}x real time; {replay_s / t_offline:.2f}x offline)"
    )
    print("lock-step recording: " + _loss_line(rec, cycle.n_samples, clock=True))
    startup_s = (min(vel.values()) - launch_start_ns) * 1e-9
    shutdown_s = (launch_end_ns - max(bat.values())) * 1e-9
    print(
        f"  start-up (launch() called -> first /gnss/vel recorded): {startup_s:6.2f} s; "
        f"shutdown (last /hev/battery recorded -> launch() returned): {shutdown_s:6.2f} s"
    )
    _print_phases(tmp / "logs_lockstep", launch_start_ns * 1e-9, max(bat.values()) * 1e-9)
    print(
        f"latency /gnss/vel -> /hev/battery, all {lat.size} samples: "
        f"p50 {np.percentile(lat, 50):.2f} ms, p99 {np.percentile(lat, 99):.2f} ms, "
        f"max {lat.max():.0f} ms (goal p99 <= 3 ms)"
    )
    print(
        f"  without the {lat.size - plain.size} beta-update samples: "
        f"p50 {np.percentile(plain, 50):.2f} ms, p99 {np.percentile(plain, 99):.2f} ms"
    )
    _print_hops(rec)
    cpu = sampler.per_node()
    total = sum(cpu.values()) or 1.0
    for name in sorted(cpu):
        per_sample_ms = 1e3 * cpu[name] / max(lat.size, 1)
        print(
            f"  CPU {name:15s} {cpu[name]:7.2f} s  ({100 * cpu[name] / total:4.1f} %, "
            f"{per_sample_ms:.2f} ms per sample, start-up included)"
        )

    nedc = write_gnss_bag(bag_cycle("nedc"), tmp / "nedc")
    rec_timed = tmp / f"rate{TIMED_RATE:g}"
    res_timed = launch(
        LaunchOptions(
            bag=nedc,
            horizon_s=900.0,
            lockstep=False,
            rate=TIMED_RATE,
            record=rec_timed,
            env=_env(domain_id),
            log_dir=tmp / f"logs_rate{TIMED_RATE:g}",
        )
    )
    n = cycle_from_gnss_bag(nedc).n_samples
    print(
        f"timed replay NEDC at --rate {TIMED_RATE:g} ({n} samples, "
        f"{res_timed.wall_time_s:.1f} s wall, "
        f"exit {'ok' if res_timed.ok else res_timed.returncodes}): " + _loss_line(rec_timed, n)
    )
    print(f"(recordings and logs in {tmp})")


if __name__ == "__main__":
    main()
