"""Reliability of the node graph, one test per row of docs/reliability.md: bad input,
faults, kills, foreign graphs, start-up races, through the real ``hev-ecms launch`` CLI.

Every launch runs on a domain the launcher leases and verifies free (or, where a test forces
one, a domain this module leased), LOCALHOST discovery, and stops every process it started (the
launcher; a test that starts a CLI run waits for it or kills it in ``finally``). Fault bags are
short (150-400 s cycles, H = 60 s) so the module stays within a few minutes on 2 cores; the
bags come from ``bag.faults`` (clean GNSS messages of ``bag.gnss`` with the fault applied).

Each test asserts the outcome (exit code, what the summary and /diagnostics say), a bound on
the time to detect a failure (generous: a shared 2-core machine), and, where nothing should be
lost, that the recording holds one message per sample on every per-sample topic.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from benchmarks.bench_stops import node_children

from .conftest import REPO, VENV_BIN, run_cli

pytest.importorskip("rclpy")
pytestmark = [pytest.mark.ros, pytest.mark.slow]

HORIZON = 60.0
CLI = [str(VENV_BIN / "hev-ecms"), "launch"]
# generous bounds for a loaded 2-core machine (the measured values are in docs/reliability.md)
START_BOUND_S = 90.0  # a whole short run, start-up included
REFUSE_BOUND_S = 30.0  # refused before any node starts (the CLI's own imports and checks)
DETECT_BOUND_S = 20.0  # from the fault to the launcher's verdict


def _env(**extra: str) -> dict[str, str]:
    env = dict(os.environ)
    env.pop("ROS_DOMAIN_ID", None)  # the launcher leases a verified free one
    env.pop("ROS_STATIC_PEERS", None)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["HEV_ECMS_CONFIG_DIR"] = str(REPO / "config")
    env.update(extra)
    return env


class Run:
    """One ``hev-ecms launch`` CLI run: exit code, output, wall time, its recording."""

    def __init__(self, rc: int, out: str, wall_s: float, record: Path, logs: Path) -> None:
        self.rc, self.out, self.wall_s, self.record, self.logs = rc, out, wall_s, record, logs

    def recording(self) -> Any:
        from hev_ecms_ros.recording import read_recording

        return read_recording(self.record)

    def summary(self) -> Any:
        from hev_ecms_ros.recording import summary

        return summary(self.recording())

    def counters(self, node: str) -> dict[str, str]:
        return self.recording().diagnostics.get(node, {})

    def counts(self) -> dict[str, int]:
        from rosbags.rosbag2 import Reader

        with Reader(self.record) as r:
            return {c.topic: c.msgcount for c in r.connections}


def _argv(bag: Path, tmp: Path, name: str, *extra: str) -> tuple[list[str], Path, Path]:
    record, logs = tmp / f"rec_{name}", tmp / f"logs_{name}"
    return (
        [
            *CLI,
            "--bag",
            str(bag),
            "--horizon",
            str(HORIZON),
            "--record",
            str(record),
            "--log-dir",
            str(logs),
            *extra,
        ],
        record,
        logs,
    )


def launch(
    bag: Path,
    tmp: Path,
    name: str,
    *extra: str,
    env: dict[str, str] | None = None,
    timeout: float = 300.0,
) -> Run:
    argv, record, logs = _argv(bag, tmp, name, *extra)
    t = time.monotonic()
    p = subprocess.run(argv, env=env or _env(), capture_output=True, text=True, timeout=timeout)
    out = p.stdout + p.stderr
    assert "Traceback" not in out, out
    return Run(p.returncode, out, time.monotonic() - t, record, logs)


# What the tests observed, one row per case: written as JSON lines to $HEV_RELIABILITY_TABLE
# when that is set (docs/reliability.md's table is made from such a file), else discarded.
OBSERVED: list[dict[str, Any]] = []


@pytest.fixture(scope="module", autouse=True)
def _observed_table() -> Iterator[None]:
    yield
    out = os.environ.get("HEV_RELIABILITY_TABLE")
    if out:
        with open(out, "a", encoding="utf-8") as fh:
            for row in OBSERVED:
                fh.write(json.dumps(row) + "\n")
    OBSERVED.clear()


def _detected(run: Run) -> float | None:
    m = re.search(r"detected:   ([0-9.]+) s after the launch", run.out)
    return float(m.group(1)) if m else None


def _observe(case: str, run: Run, lost: int | str, **extra: Any) -> None:
    failed = re.search(r"FAILED:     (.*)", run.out)
    refused = [ln for ln in run.out.splitlines() if ln.strip()] if run.rc == 2 else []
    OBSERVED.append(
        {
            "case": case,
            "rc": run.rc,
            "wall_s": round(run.wall_s, 1),
            "detected_s": _detected(run),
            "failure": failed.group(1) if failed else (refused[0] if refused else None),
            "lost": lost,
            **extra,
        }
    )


def _missing(run: Run, played: int, ns: str = "") -> int:
    """Per-sample messages of the ``played`` GNSS samples that the recording lacks."""
    counts = run.counts()
    s = run.summary()
    n = played + s.flags.get("interpolated", 0)
    want = {t: n for t in ("/hev/demand", "/hev/battery", "/hev/fuel")}
    want.update({t: played for t in ("/gnss/fix", "/gnss/vel")})
    want["/hev/torque_split"] = want["/hev/beta"] = s.samples
    return sum(max(0, w - counts.get(ns + t, 0)) for t, w in want.items())


def _unanswered(run: Run) -> str:
    """A failed run's recording: GNSS samples recorded without their plant answer (in flight
    when the run stopped) -- or that no recording was written."""
    if not (run.record / "metadata.yaml").exists():
        return "no recording"
    counts = run.counts()  # any namespace: the recording holds one graph's topics
    vel = sum(n for t, n in counts.items() if t.endswith("/gnss/vel"))
    battery = sum(n for t, n in counts.items() if t.endswith("/hev/battery"))
    return f"{vel - battery} of {vel} recorded samples unanswered"


def _assert_nothing_lost(run: Run, played: int, ns: str = "") -> None:
    """Every GNSS sample the replay played (``played``) got its answers, all recorded: a demand
    per sample (+ the interpolated ones), a split per simulated sample, a battery and a fuel
    message per demand (an acknowledgement for a skipped sample)."""
    counts = run.counts()
    s = run.summary()
    assert s.complete, run.out
    interpolated = s.flags.get("interpolated", 0)
    assert s.samples + s.skipped == played + interpolated, (s.samples, s.skipped, played)
    for t in ("/gnss/fix", "/gnss/vel"):
        assert counts[ns + t] >= played, (t, counts[ns + t], played)
    for t in ("/hev/demand", "/hev/battery", "/hev/fuel"):
        assert counts[ns + t] >= played + interpolated, (t, counts[ns + t])
    for t in ("/hev/torque_split", "/hev/beta"):  # one beta with each split
        assert counts[ns + t] >= s.samples, (t, counts[ns + t])


@pytest.fixture(scope="module")
def cycle() -> Any:
    from hev_ecms_ros.bag.gnss import bag_cycle

    return bag_cycle("scenario1").window(0, 400)


# --------------------------------------------------------------------------------------------
# one launch with the single-sample faults, spaced so that each is judged on its own
MIXED = {
    "nan_speed": ("speed_nan", 20.0, 1.0, "nonfinite_speed", 1),
    "inf_speed": ("speed_inf", 25.0, 1.0, "nonfinite_speed", 1),
    "negative_speed": ("speed_negative", 32.0, 1.0, "reversed_velocity", 1),
    "absurd_speed": ("speed_absurd", 80.0, 1.0, "implausible_speed", 1),
    "nan_altitude": ("altitude_nan", 150.0, 1.0, "nonfinite_altitude", 1),
    "altitude_step": ("altitude_step", 170.0, 1.0, "altitude_step", 1),
    "dropout_1s_at_update": ("dropout", 180.0, 1.0, "interpolated", 1),
    "duplicate_stamp": ("duplicate", 190.0, 1.0, None, 0),
    "backward_stamp": ("backward", 200.0, 1.0, None, 0),
    # the direction checks need a displacement beyond the GNSS accuracy: 12-15 m/s here
    "reversed_velocity": ("reversed", 214.0, 8.0, "reversed_velocity", 8),
}


@pytest.fixture(scope="module")
def mixed(cycle: Any, tmp_path_factory: pytest.TempPathFactory) -> tuple[Run, Any]:
    from hev_ecms_ros.bag.faults import Fault, write_fault_bag

    tmp = tmp_path_factory.mktemp("mixed")
    c = cycle.window(0, 240)
    faults = [Fault(kind, at, dur) for kind, at, dur, _, _ in MIXED.values()]
    bag = write_fault_bag(c, tmp / "bag", faults)
    return launch(bag, tmp, "mixed"), c


@pytest.mark.parametrize("case", list(MIXED))
def test_single_sample_fault_is_answered_repaired_and_counted(
    case: str, mixed: tuple[Run, Any]
) -> None:
    run, c = mixed
    assert run.rc == 0, run.out
    assert run.wall_s < START_BOUND_S
    assert "FAILED" not in run.out
    _, at, _, counter, _ = MIXED[case]
    history = run.counters("history_node")
    replay = run.counters("replay_node")
    rec = run.recording()
    if counter is not None:
        # the count covers every fault of that kind in the bag
        want = sum(m[4] for m in MIXED.values() if m[3] == counter)
        assert int(history.get(counter, "0")) == want, history
    if case == "dropout_1s_at_update":
        # 180 s is an update time (H = 60): the interpolated sample carries the update
        k = np.flatnonzero(np.isclose(rec.time, at))
        assert k.size == 1 and int(rec.quality[k[0]]) == 4  # Quality.INTERPOLATED
        assert at in run.summary().update_time_s
    if case == "duplicate_stamp":
        assert int(replay["bag_duplicates"]) == 2  # the fix and the velocity
    if case == "backward_stamp":
        assert int(replay["bag_out_of_order"]) >= 1
    _observe(case, run, _missing(run, c.n_samples - 1), counter=counter, count=history.get(counter))
    _assert_nothing_lost(run, c.n_samples - 1)  # the dropped second comes back interpolated
    s = run.summary()
    assert s.samples + s.skipped == c.n_samples
    # the summary line reports the repairs; every sample was answered (no resend stall)
    assert f"inputs:        {s.samples} simulated" in run.out
    assert f"samples:       {s.samples} " in run.out


def test_reversed_velocity_is_held_then_skipped(mixed: tuple[Run, Any]) -> None:
    run, _ = mixed
    s = run.summary()
    # 8 reversed samples at 214..221 s: 5 held (max_gap_s), 3 skipped
    assert s.flags["held_speed"] == 5 + 4  # + the 4 single-sample speed faults
    assert s.skipped == 3
    assert int(run.counters("history_node")["skipped"]) == 3


def test_absurd_speed_does_not_reach_the_fuel(mixed: tuple[Run, Any], cycle: Any) -> None:
    """500 km/h for one sample: held, so the fuel of that sample is the previous speed's."""
    run, c = mixed
    rec = run.recording()
    at = int(MIXED["absurd_speed"][1])
    k = int(np.flatnonzero(np.isclose(rec.time, at))[0])
    assert rec.speed[k] == pytest.approx(c.speed[at - 1], rel=1e-9)
    assert rec.fuel_rate[k] < 0.01  # kg/s; 500 km/h would need several times more


# --------------------------------------------------------------------------------------------
def test_long_dropouts_are_reported_with_the_skipped_updates(cycle: Any, tmp_path: Path) -> None:
    from hev_ecms_ros.bag.faults import Fault, write_fault_bag

    faults = [Fault("dropout", 50.0, 30.0), Fault("dropout", 150.0, 120.0)]
    bag = write_fault_bag(cycle, tmp_path / "bag", faults)
    run = launch(bag, tmp_path, "dropouts")
    assert run.rc == 0, run.out
    h = run.counters("history_node")
    assert (h["dropout"], h["dropout_s"], h["update_skipped"]) == ("2", "150", "3"), h
    s = run.summary()
    # updates 0, 60 (in the 30 s gap: skipped), 120, 180 and 240 (in the 120 s gap), 300, 360
    assert s.update_time_s == (0.0, 120.0, 300.0, 360.0)
    assert s.samples == cycle.n_samples - 150 and s.flags == {"after_gap": 2}
    _observe("dropouts_30s_120s", run, _missing(run, cycle.n_samples - 150), counters=h)
    _assert_nothing_lost(run, cycle.n_samples - 150)
    assert "dropout 2" in run.out and "update_skipped 3" in run.out


# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("topic_missing", "no /gnss/vel topic"),
        ("rate_0.1hz", "10 s apart (median), more than the longest gap"),
        ("bad_config", "gnss.max_gap_s: must be >= 0.0"),
        ("rate_0", "--rate must be a positive real-time factor"),
    ],
)
def test_bad_input_is_refused_before_anything_starts(
    case: str, message: str, cycle: Any, tmp_path: Path
) -> None:
    import shutil

    from hev_ecms_ros.bag.faults import write_fault_bag, write_rate_bag
    from hev_ecms_ros.bag.gnss import write_gnss_bag

    c = cycle.window(0, 60)
    env = _env()
    extra: list[str] = []
    if case == "topic_missing":
        bag = write_fault_bag(c, tmp_path / "bag", drop_topic="/gnss/vel")
    elif case == "rate_0.1hz":
        bag = write_rate_bag(c, tmp_path / "bag", 0.1)
    else:
        bag = write_gnss_bag(c, tmp_path / "bag")
    if case == "bad_config":
        cfg = tmp_path / "config"
        shutil.copytree(REPO / "config", cfg)
        text = (cfg / "gnss.yaml").read_text()
        (cfg / "gnss.yaml").write_text(text.replace("max_gap_s: 5.0", "max_gap_s: -1.0"))
        env["HEV_ECMS_CONFIG_DIR"] = str(cfg)
    if case == "rate_0":
        extra = ["--rate", "0"]
    run = launch(bag, tmp_path, case, *extra, env=env)
    _observe(case, run, "none played")
    assert run.rc == 2, run.out
    assert message in run.out, run.out
    lines = [ln for ln in run.out.splitlines() if ln.strip()]
    assert len(lines) == 1, run.out  # one clear line
    assert not run.logs.exists()  # no node was started
    assert run.wall_s < REFUSE_BOUND_S


def test_timeout_ends_the_run_with_a_failure(tmp_path: Path) -> None:
    from hev_ecms_ros.bag.gnss import bag_cycle, write_gnss_bag

    # the whole of scenario 1 (3601 samples): no run of it fits in 4 s (a 400-sample bag once
    # did, after the graph got faster, and the run then rightly ended with exit 0)
    bag = write_gnss_bag(bag_cycle("scenario1"), tmp_path / "bag")
    run = launch(bag, tmp_path, "timeout", "--timeout", "4")
    _observe("timeout_4s", run, _unanswered(run))
    assert run.rc == 1, run.out
    assert "FAILED:     timeout: the run was stopped after 4 s" in run.out
    assert run.wall_s < 4 + 3 * 15.0  # then every process stopped (each stage <= 5 s)


# --------------------------------------------------------------------------------------------
def _wait_playing(logs: Path, p: subprocess.Popen[str], timeout: float = 120.0) -> None:
    log = logs / "replay_node.log"
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and p.poll() is None:
        if log.exists() and "graph ready" in log.read_text(errors="replace"):
            return
        time.sleep(0.1)
    raise AssertionError(
        f"the replay did not start playing: {log.read_text() if log.exists() else ''}"
    )


class Background:
    """A CLI launch in the background; always waited for (or killed) on exit."""

    def __init__(self, bag: Path, tmp: Path, name: str, *extra: str, env: dict[str, str]):
        argv, self.record, self.logs = _argv(bag, tmp, name, *extra)
        self.t0 = time.monotonic()
        self.p = subprocess.Popen(
            argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )

    def finish(self, timeout: float = 300.0) -> Run:
        out, _ = self.p.communicate(timeout=timeout)
        assert "Traceback" not in out, out
        return Run(self.p.returncode, out, time.monotonic() - self.t0, self.record, self.logs)

    def __enter__(self) -> Background:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGINT)  # the launcher stops its nodes
            try:
                self.p.wait(60)
            except subprocess.TimeoutExpired:
                for pid in node_children(self.p.pid).values():
                    os.kill(pid, signal.SIGKILL)
                self.p.kill()
                self.p.wait()


@pytest.mark.parametrize(
    "node",
    ["history_node", "predictor_node", "ecms_node", "plant_node", "recorder_node", "replay_node"],
)
def test_a_killed_node_fails_the_run_at_once(node: str, tmp_path: Path) -> None:
    from hev_ecms_ros.bag.gnss import bag_cycle, write_gnss_bag

    # 1800 samples: still playing 1 s after the start, however fast the graph gets
    bag = write_gnss_bag(bag_cycle("scenario1").window(0, 1800), tmp_path / "bag")
    with Background(bag, tmp_path, "kill", env=_env()) as bg:
        _wait_playing(bg.logs, bg.p)
        time.sleep(1.0)  # playing (0.5 s after the graph is ready)
        pid = node_children(bg.p.pid)[node]
        t_kill = time.time()  # the launcher reports its detection in epoch seconds too
        os.kill(pid, signal.SIGKILL)
        run = bg.finish()
    m = re.search(r"detected: .* \(at ([0-9.]+) s epoch\)", run.out)
    assert m is not None, run.out
    detect = float(m.group(1)) - t_kill
    _observe(f"kill_{node}", run, _unanswered(run), after_kill_s=round(detect, 2))
    assert run.rc == 1, run.out
    if node == "replay_node":
        assert "the replay exited with code -9" in run.out, run.out
    else:
        assert f"FAILED:     {node} was killed by signal 9 (exit code -9)" in run.out
        assert f"{node} log {run.logs / (node + '.log')}" in run.out
    assert 0.0 < detect < 5.0, run.out  # the launcher polls every 0.1 s
    # every other process was stopped on SIGINT
    assert "did not stop on SIGINT" not in run.out, run.out
    assert not node_children(bg.p.pid)


# --------------------------------------------------------------------------------------------
def test_two_graphs_forced_onto_one_domain(cycle: Any, tmp_path: Path) -> None:
    """A foreign graph on the chosen domain: refused before start (root namespace: the UDP
    port scan), or found while the run goes on (a second graph in the same namespace): by the
    node list, or, when the other graph has left already, by its data in ours (the recorder's
    GID check). The first graph always fails: it sees the second's nodes, or its recorder the
    second's data first (the recorder takes a message before the node list's next look). The
    second one fails too, or, when none of the first graph's data reached it, runs to the end
    with a recording of its own data only: one message per sample on every per-sample topic
    (the independent reader's counts), and the beta of every sample equal to its offline run."""
    from hev_ecms_ros.bag.gnss import bag_cycle, cycle_from_gnss_bag, write_gnss_bag
    from hev_ecms_ros.core.powertrain import Powertrain
    from hev_ecms_ros.core.scenario.run import run_scenario
    from hev_ecms_ros.domain import lease_domain

    long = write_gnss_bag(bag_cycle("scenario1").window(0, 1800), tmp_path / "long")
    with lease_domain() as lease:
        env = _env(ROS_DOMAIN_ID=str(lease.domain_id))
        # the first graph replays at 10x real time (180 s for the bag): it is still running
        # when the second one has started, however slow the machine (in lock-step it once
        # finished its 1800 samples before the second graph's nodes appeared)
        with Background(
            long, tmp_path, "a", "--horizon", "900", "--namespace", "car1", "--rate", "10", env=env
        ) as a:
            _wait_playing(a.logs, a.p)
            b = launch(long, tmp_path, "b", env=env)  # root namespace: refused at once
            assert b.rc == 2, b.out
            assert f"ROS_DOMAIN_ID={lease.domain_id} is in use on this host" in b.out
            assert b.wall_s < REFUSE_BOUND_S and not b.logs.exists()
            t_c = time.monotonic()
            c = launch(long, tmp_path, "c", "--horizon", "900", "--namespace", "car1", env=env)
            run_a = a.finish()
    _observe("foreign_graph_root_ns_refused", b, "none played")
    _observe("foreign_graph_same_ns_first", run_a, _unanswered(run_a))
    assert run_a.rc == 1, run_a.out
    assert "a foreign graph joined the domain" in run_a.out, run_a.out
    assert "appear twice" in run_a.out or "a foreign graph's data reached /car1/" in run_a.out
    assert c.wall_s < START_BOUND_S
    assert time.monotonic() - t_c < START_BOUND_S
    if c.rc != 0:  # found: by the node list (both ran at once), or by the first graph's data
        how = "node list" if "appear twice" in c.out else "foreign data"
        _observe("foreign_graph_same_ns_second", c, _unanswered(c), found_by=how)
        assert c.rc == 1, c.out
        assert "a foreign graph joined the domain" in c.out, c.out
        assert "appear twice" in c.out or "a foreign graph's data reached /car1/" in c.out
        return
    # nothing of the first graph reached the second: its recording is its own run's
    s = c.summary()
    counts = c.counts()
    played = 1800
    _observe("foreign_graph_same_ns_second", c, _missing(c, played, "/car1"), found_by="none")
    interpolated = s.flags.get("interpolated", 0)
    want = {"/gnss/fix": played, "/gnss/vel": played}
    want.update({t: played + interpolated for t in ("/hev/demand", "/hev/battery", "/hev/fuel")})
    want.update({t: s.samples for t in ("/hev/torque_split", "/hev/beta", "/hev/gear")})
    got = {t: counts.get("/car1" + t, 0) for t in want}
    if c.counters("replay_node").get("resends", "0") == "0":
        assert got == want, c.out
    else:  # a re-sent sample is answered again (recorded twice): a beta goes with each split
        assert all(got[t] >= n for t, n in want.items()), (got, want)
        assert got["/hev/beta"] == got["/hev/torque_split"], got
    off = run_scenario(
        cycle_from_gnss_bag(long), Powertrain(), "predictive", horizon_s=900.0, per_sample=True
    )
    np.testing.assert_array_equal(c.recording().beta, off.beta)


def test_two_namespaced_vehicles_share_a_domain_and_match_offline(tmp_path: Path) -> None:
    from hev_ecms_ros.bag.gnss import bag_cycle, cycle_from_gnss_bag, write_gnss_bag
    from hev_ecms_ros.core.powertrain import Powertrain
    from hev_ecms_ros.core.scenario.run import run_scenario
    from hev_ecms_ros.domain import lease_domain

    bags = {
        "car1": write_gnss_bag(bag_cycle("scenario1").window(0, 300), tmp_path / "b1"),
        "car2": write_gnss_bag(bag_cycle("scenario2").window(600, 900), tmp_path / "b2"),
    }
    with lease_domain() as lease:
        env = _env(ROS_DOMAIN_ID=str(lease.domain_id))
        bgs = {
            ns: Background(bag, tmp_path, ns, "--namespace", ns, env=env)
            for ns, bag in bags.items()
        }
        try:
            runs = {ns: bg.finish() for ns, bg in bgs.items()}
        finally:
            for bg in bgs.values():
                bg.__exit__()
    for ns, run in runs.items():
        _observe(f"two_vehicles_{ns}", run, _missing(run, run.summary().samples, f"/{ns}"))
        assert run.rc == 0, run.out
        rec = run.recording()
        assert rec.namespace == f"/{ns}"
        assert f"/{ns}/hev/demand" in run.counts()
        off = run_scenario(
            cycle_from_gnss_bag(bags[ns]),
            Powertrain(),
            "predictive",
            horizon_s=HORIZON,
            per_sample=True,
        )
        np.testing.assert_array_equal(rec.beta, off.beta)  # beta of every sample
        np.testing.assert_allclose(rec.soc, off.soc, rtol=1e-9, atol=0.0)
        np.testing.assert_allclose(rec.fuel_cumulative, off.cumulative_fuel, rtol=1e-9, atol=0.0)
        _assert_nothing_lost(run, off.soc.size, f"/{ns}")


# --------------------------------------------------------------------------------------------
def test_cold_cache_start_ups_lose_no_sample(cycle: Any, tmp_path: Path) -> None:
    """A start-up race (docs/reliability.md) shows most with an empty bytecode cache (slow imports):
    several launches, each with a fresh PYTHONPYCACHEPREFIX, all complete with every message."""
    from hev_ecms_ros.bag.gnss import write_gnss_bag

    c = cycle.window(0, 120)
    bag = write_gnss_bag(c, tmp_path / "bag")
    for i in range(3):
        cache = tmp_path / f"pycache_{i}"
        cache.mkdir()
        env = _env(PYTHONPYCACHEPREFIX=str(cache))
        env.pop("PYTHONDONTWRITEBYTECODE", None)  # so that the cache fills: proof it was used
        run = launch(bag, tmp_path, f"cold{i}", env=env)
        _observe(f"cold_cache_{i}", run, _missing(run, c.n_samples))
        assert run.rc == 0, run.out
        assert run.wall_s < START_BOUND_S
        _assert_nothing_lost(run, c.n_samples)
        assert any(cache.rglob("*.pyc"))  # the cache really was cold and filled


def test_a_node_stopped_while_it_imports_exits_cleanly(tmp_path: Path) -> None:
    """SIGINT inherited as ignored (a background job of a non-interactive shell) and a SIGINT
    during the node's (cold) imports: the node must still exit, with code 0 and no traceback.
    Before the interpreter runs the node's first line nothing in the node can help (a signal
    the kernel discards is gone): there the launcher's own fix applies, its children start
    with SIGINT at the default, and a SIGINT at once still ends them (not cleanly: Python
    reports the interrupted start-up, but the process is gone)."""
    from hev_ecms_ros.domain import lease_domain

    with lease_domain() as lease:
        env = _env(
            PYTHONPYCACHEPREFIX=str(tmp_path / "pycache"), ROS_DOMAIN_ID=str(lease.domain_id)
        )
        for delay in (0.0, 0.3, 0.7, 1.2, 2.0):  # after the handler is installed: the imports
            code, out = _stop_while_starting(env, delay, ignore=True)
            assert code == 0 and "Traceback" not in out, (delay, out)
        for delay in (0.0, 0.05):
            # it ends (_stop_while_starting fails on a hang); before the node's first line
            # Python itself reports the interrupted start-up, so only the exit is asserted
            _stop_while_starting(env, delay, ignore=False)


def _stop_while_starting(env: dict[str, str], delay: float, ignore: bool) -> tuple[int, str]:
    p = subprocess.Popen(
        [str(VENV_BIN / "plant_node")],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        # SIGINT ignored as a background job inherits it, or at the default as the launcher
        # starts its children (whatever this test process inherited)
        preexec_fn=_ignore_sigint if ignore else _default_sigint,
    )
    if ignore:
        # until the node's first line has run (its SIGINT handler shows in /proc): a SIGINT
        # before it, with SIGINT inherited as ignored, is discarded by the kernel (the launcher
        # side covers that window, see the docstring)
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and p.poll() is None and not _catches_sigint(p.pid):
            time.sleep(0.005)
    time.sleep(delay)
    p.send_signal(signal.SIGINT)
    try:
        out, _ = p.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        p.kill()
        out, _ = p.communicate()
        raise AssertionError(f"SIGINT after {delay} s ignored: {out}") from None
    return p.returncode, out


def _catches_sigint(pid: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    caught = next(ln for ln in status.splitlines() if ln.startswith("SigCgt:"))
    return bool(int(caught.split()[1], 16) & (1 << (signal.SIGINT - 1)))


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


# --------------------------------------------------------------------------------------------
KILL_MARGIN_S = 1.0  # scheduling of a starved recorder (the margin of test_recorder's kill bound)


def _recorder_periods() -> tuple[float, float]:
    """recorder_node's flush and take periods in s, from config/nodes.yaml."""
    import yaml

    nodes = yaml.safe_load((REPO / "config" / "nodes.yaml").read_text())
    p = nodes["recorder_node"]["ros__parameters"]
    return float(p["flush_period_s"]), float(p["take_period_s"])


def test_a_recorder_killed_mid_drive_keeps_all_but_the_last_flush(tmp_path: Path) -> None:
    """SIGKILL recorder_node inside a full lock-step launch that records split files: every file
    but the last is complete, the last is repaired, the recording is a gap-free prefix of the
    drive, and what it lost is the receive time after its last flush.

    The loss is measured as the kill's wall time minus the last recorded receive time (an upper
    bound: it also counts any pause of the graph just before the kill). Its bound follows from
    the recorder's periods (config/nodes.yaml): a message is written at the take after its
    arrival (take_period_s) and on disk at the next flush (flush_period_s); KILL_MARGIN_S more
    allows for a recorder starved of CPU on a loaded machine (its timers fire late; at load 24
    a lock-step graph ran at 15 samples/s and the gap reached 0.48 s). The goal of 0.5 s is
    reported (docs/reliability.md), not asserted."""
    from hev_ecms_ros.bag.gnss import bag_cycle, write_gnss_bag
    from hev_ecms_ros.bag.reader import BagReader
    from hev_ecms_ros.codec import unpack_demand_sample

    flush_s, take_s = _recorder_periods()
    bound_s = flush_s + take_s + KILL_MARGIN_S
    bag = write_gnss_bag(bag_cycle("scenario1"), tmp_path / "bag")  # 3600 samples
    split = ("--max-bag-duration", "1", "--max-bag-size", "400000")
    with Background(bag, tmp_path, "reckill", *split, env=_env()) as bg:
        _wait_playing(bg.logs, bg.p)
        # mid-drive, two files after the one the drive began in (the files before it hold
        # the start-up's /diagnostics, split by the 1 s limit while the graph got ready)
        third = bg.record / f"rec_reckill_{len(list(bg.record.glob('*.mcap'))) + 1}.mcap"
        deadline = time.monotonic() + 120.0
        while not third.exists():
            assert bg.p.poll() is None and time.monotonic() < deadline, f"no {third.name}"
            time.sleep(0.05)
        pid = node_children(bg.p.pid)["recorder_node"]
        t_kill = time.time()  # the recorder's log times are receive times, epoch s
        os.kill(pid, signal.SIGKILL)
        run = bg.finish()
    assert run.rc == 1, run.out
    assert "FAILED:     recorder_node was killed by signal 9 (exit code -9)" in run.out
    assert "did not stop on SIGINT" not in run.out, run.out
    assert not node_children(bg.p.pid)
    r = BagReader(run.record)
    names = [f.name for f in r.files]
    assert len(names) >= 3 and names == [f"rec_reckill_{i}.mcap" for i in range(len(names))]
    # each file was finished when the next began: only the last one is unfinished
    assert [f.name for f in r.unfinished] == [names[-1]]
    # what was kept: the demand samples 0, 1, 2, ... without a gap or a repeat, across files
    demands = [
        (raw.log_time_ns, unpack_demand_sample(m)[1]) for raw, m in r.decoded(["/hev/demand"])
    ]
    times = [t for _, t in demands]
    assert times and times == [times[0] + k for k in range(len(times))]
    lost_s = t_kill - r.end_ns * 1e-9
    kept = {t.name: t.message_count for t in r.topics.values()}
    # the independent reader, after bag-repair, reads the same counts

    fixed = run_cli("bag-repair", str(run.record))
    assert fixed.returncode == 0, fixed.stderr
    from rosbags.rosbag2 import Reader

    with Reader(run.record) as rb:
        assert {c.topic: c.msgcount for c in rb.connections} == kept
    assert BagReader(run.record).metadata["relative_file_paths"] == names  # type: ignore[index]
    span_s = (demands[-1][0] - demands[0][0]) * 1e-9  # the drive's pace while recorded
    sim_per_wall = (times[-1] - times[0]) / span_s if span_s > 0 else float("nan")
    _observe(
        "kill_recorder_split",
        run,
        f"{lost_s:.3f} s of receive time",
        files=len(names),
        samples_kept=len(times),
        sim_s_lost_at_this_pace=round(lost_s * sim_per_wall, 1),
    )
    print(
        f"\nrecorder killed mid-drive: {len(names)} files, {len(times)} samples kept, lost "
        f"{lost_s:.3f} s of receive time (bound {bound_s:.2f} s; at this run's "
        f"{sim_per_wall:.0f} samples/s that is {lost_s * sim_per_wall:.0f} s of drive)"
    )
    assert -0.01 <= lost_s <= bound_s, (lost_s, bound_s)
