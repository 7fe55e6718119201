"""Stop campaign: many launches of the graph, each stopped at a random moment of its drive, and
each stop classified clean or abnormal. ``python -m benchmarks stops [--launches 200]
[--busy 2] [--executor events|single] [--seed 0] [--kinds sigint,sigkill] [--out DIR]``.

Each launch is the real ``hev-ecms launch`` CLI in lock-step (H = 60 s) on scenario 1 (3600
samples, written once as a GNSS bag), in its own session, with ``HEV_ECMS_EXECUTOR`` set, on a
domain the launcher leases and verifies free (LOCALHOST discovery). Once the replay logs
"graph ready", the run waits a random time (uniform in 0..``--stop-window-s``, seeded per run)
and then stops the graph in one of two ways, alternating run by run:

* ``sigint``: SIGINT to the launcher's process group, as Ctrl-C in a terminal does (every node
  gets it from the terminal, then again from the launcher's ordered stop);
* ``sigkill``: SIGKILL to one node chosen at random (seeded), the launcher then stops the rest.

``--busy N`` runs N busy-loop processes beside the campaign (CPU starvation, as on a loaded
onboard computer). A run whose replay had already finished at the stop moment is counted as
"ended before the stop" and not judged.

A run is clean (:func:`classify`) when all of these hold, else abnormal with every reason named:

* exit codes: every node 0 except the SIGKILLed one (-9); the launcher 1 with the cause named
  ("interrupted (SIGINT)" or "<node> was killed by signal 9"); no "stopping:" escalation (a node
  that needed SIGTERM or SIGKILL), no traceback, no fatal error or stack dump in any log;
* down: every node not SIGKILLed gone (exited) within ``STOP_BOUND_S`` of the stop, polled from
  /proc every ``POLL_S``;
* the recording complete (:func:`check_recording`):
  - not the recorder killed: every file finished (summary, metadata.yaml), read by ``rosbags``
    with the same counts, the demand samples a gap-free prefix of the drive, and every recorded
    sample answered on every per-sample topic but at most the one in flight at the stop, which
    got as far down the pipeline as it got (lock-step: the replay sends a sample after the
    previous one's answer; :func:`_check_chain`);
  - the recorder killed: ``bag-repair`` completes the bag, ``rosbags`` reads it, the demand
    samples a gap-free prefix, and the receive time lost (the kill's time minus the last
    recorded receive time) within the recorder's flush + take period (config/nodes.yaml) plus
    ``KILL_MARGIN_S`` (a starved recorder's timers fire late).

Every run is one JSON line in ``OUT/runs.jsonl`` (its logs are kept under ``OUT/runs/`` only when
it is abnormal); the table of counts per class, the stop times and the load average are printed
at the end (docs/reliability.md, "Stops: the campaign"). Nothing is asserted.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from hev_ecms_ros.launch_options import ALL_NODES

STOP_BOUND_S = 2.0  # every node not killed gone within this of the stop
POLL_S = 0.01  # /proc poll period of the down times
DUMP_AT_S = 1.5  # a node still running then is asked for a stack dump (DownWatch)
KILL_MARGIN_S = 1.0  # a starved recorder's timers fire late (test_reliability's kill bound)
RUN_TIMEOUT_S = 180.0  # a launch that has not ended by then is killed and judged "hung"
STOP_GRACE_S = 10.0  # an interrupted campaign waits this long for the current launch to stop
HORIZON_S = 60.0
# the per-sample topics in pipeline order: replay, history, ecms, plant
PIPELINE = (
    ("/gnss/fix", "/gnss/vel"),
    ("/hev/demand",),
    ("/hev/torque_split", "/hev/beta", "/hev/gear"),
    ("/hev/battery", "/hev/fuel"),
)
PIPELINE_NODES = ("replay_node", "history_node", "ecms_node", "plant_node")  # who publishes each
RECORDER = "recorder_node"
FATAL = re.compile(
    r"Traceback \(most recent|Fatal Python error|Segmentation fault|\[FATAL\]"
    r"|Exception in '\w+' callback"
)


@dataclass
class RecordingCheck:
    """What the recording of a stopped run held: ``complete`` and, if not, ``why``."""

    complete: bool
    why: str = ""
    counts: dict[str, int] = field(default_factory=dict)
    samples: int = 0  # demand samples kept
    lost_s: float | None = None  # the recorder killed: receive time lost


@dataclass
class Outcome:
    """One run of the campaign."""

    run: int
    kind: str  # sigint | sigkill
    target: str | None  # the node SIGKILLed
    executor: str
    stop_after_s: float  # planned wait after "graph ready"
    stop_epoch_s: float | None = None  # time.time() at the stop
    phases: dict[str, dict[str, float]] = field(default_factory=dict)  # node -> phase -> s
    launcher_rc: int | None = None
    codes: dict[str, int | None] = field(default_factory=dict)
    down_s: dict[str, float | None] = field(default_factory=dict)  # node -> s after the stop
    failed_line: str = ""
    escalations: list[str] = field(default_factory=list)
    fatal: list[str] = field(default_factory=list)  # log lines of a traceback/crash/dump
    recording: RecordingCheck | None = None
    ended_before_stop: bool = False
    failed_start: bool = False  # the graph never got ready: not a stop (counted apart)
    hung: bool = False
    load1: float = 0.0
    wall_s: float = 0.0
    abnormal: list[str] = field(default_factory=list)


def classify(o: Outcome, bound_s: float = STOP_BOUND_S) -> list[str]:
    """The reasons ``o`` is abnormal (empty: a clean stop); see the module docstring."""
    why: list[str] = []
    if o.hung:
        why.append("hung: the launch had not ended after the run timeout")
    for node in ALL_NODES:
        code = o.codes.get(node)
        want = -9 if node == o.target else 0
        if code != want:
            why.append(f"exit: {node}={code} (expected {want})")
    if o.kind == "sigint":
        cause = "interrupted (SIGINT)"
    else:
        cause = (
            "the replay exited with code -9"
            if o.target == "replay_node"
            else f"{o.target} was killed by signal 9"
        )
    if o.launcher_rc != 1 or cause not in o.failed_line:
        why.append(f"launcher: rc {o.launcher_rc}, FAILED {o.failed_line!r} (expected {cause!r})")
    why += [f"escalation: {e}" for e in o.escalations]
    why += [f"fatal: {line}" for line in o.fatal[:3]]
    for node in ALL_NODES:
        if node == o.target:
            continue
        down = o.down_s.get(node)
        if down is None or down > bound_s:
            why.append(f"down: {node} after {down} s (bound {bound_s:g} s)")
    if o.recording is None or not o.recording.complete:
        why.append(f"recording: {o.recording.why if o.recording else 'not checked'}")
    return why


def check_recording(
    path: Path,
    *,
    recorder_killed: bool,
    t_stop_epoch: float,
    lost_bound_s: float,
    killed: str | None = None,
) -> RecordingCheck:
    """See the module docstring (the recording of a stopped run)."""
    from rosbags.rosbag2 import Reader

    from hev_ecms_ros.bag.reader import BagReader
    from hev_ecms_ros.codec import unpack_demand_sample

    if not path.exists():
        return RecordingCheck(False, "no recording directory")
    lost_s = None
    try:
        if recorder_killed:
            from hev_ecms_ros.bag.repair import repair_bag

            repair_bag(path)
        elif not (path / "metadata.yaml").is_file():
            return RecordingCheck(False, "no metadata.yaml: the recorder did not close the bag")
        r = BagReader(path)
        if r.unfinished:
            return RecordingCheck(False, f"unfinished: {r.problems()[0]}")
        ours = {t.name: t.message_count for t in r.topics.values()}
        counts: dict[str, int] = {}
        with Reader(path) as rb:
            for c in rb.connections:
                counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
        demand = ["/hev/demand"] if "/hev/demand" in ours else []  # none yet: an empty prefix
        times = [unpack_demand_sample(m)[1] for _, m in r.decoded(demand)] if demand else []
        end_s = r.end_ns * 1e-9
    except (ValueError, OSError, KeyError) as exc:
        return RecordingCheck(False, f"unreadable: {type(exc).__name__}: {exc}")
    out = RecordingCheck(True, counts=counts, samples=len(times))
    if ours != counts:
        return _bad(out, f"rosbags counts {counts} differ from the reader's {ours}")
    if times != [times[0] + k for k in range(len(times))] if times else False:
        return _bad(out, "the demand samples are not a gap-free prefix")
    if recorder_killed:
        out.lost_s = lost_s = t_stop_epoch - end_s
        if not -0.01 <= lost_s <= lost_bound_s:
            return _bad(out, f"lost {lost_s:.3f} s of receive time (bound {lost_bound_s:.2f} s)")
        return out
    return _check_chain(out, counts, killed)


def _check_chain(
    out: RecordingCheck, counts: Mapping[str, int], killed: str | None = None
) -> RecordingCheck:
    """Lock-step: the replay sends a sample once the previous one is answered, so at the stop
    at most one sample is in flight, and it got as far down the pipeline as it got: each
    stage's count is at most the one before it (a message of a stage recorded without its
    input's would be an input lost), and the first and last stages differ by at most 1."""
    stages = [[counts.get(t, 0) for t in stage] for stage in PIPELINE]
    cut = PIPELINE_NODES.index(killed) if killed in PIPELINE_NODES else -1
    for k, (up, down) in enumerate(itertools.pairwise(stages)):
        # a SIGKILLed node may die between the publishes of one sample: its own stage's
        # topics then differ by one, and the next stage may hold the one it got
        if max(down) > (max(up) if k == cut else min(up)):
            return _bad(out, f"a stage holds more than its input: {dict(counts)}")
    if max(stages[0]) - min(stages[-1]) > 1:
        return _bad(out, f"more than the sample in flight unanswered: {dict(counts)}")
    return out


def _bad(c: RecordingCheck, why: str) -> RecordingCheck:
    c.complete, c.why = False, why
    return c


# --- the launch ---------------------------------------------------------------------------
def node_children(pid: int) -> dict[str, int]:
    """node name -> pid of ``pid``'s children (a launcher's node processes; the tests use it
    too)."""
    out = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            cmd = (d / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) != pid:
            continue
        for part in cmd[:2]:
            name = Path(part.decode(errors="replace")).name
            if name.endswith("_node"):
                out[name] = int(d.name)
    return out


def _alive(pid: int) -> bool:
    """Running (not exited: gone, or a zombie its parent has not reaped yet)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


class DownWatch(threading.Thread):
    """From ``start()`` (the stop), the time each pid stops running; a node still running
    ``DUMP_AT_S`` after the stop is asked for a stack dump (SIGUSR1: faulthandler writes every
    thread's stack into its log, kept with an abnormal run) to show where it was."""

    def __init__(self, pids: Mapping[str, int], t0: float) -> None:
        super().__init__(daemon=True)
        self.pids, self.t0 = dict(pids), t0
        self.down: dict[str, float | None] = {n: None for n in pids}
        self.stop = threading.Event()

    def run(self) -> None:
        left = dict(self.pids)
        dumped = False
        while left and not self.stop.is_set():
            for name, pid in list(left.items()):
                if not _alive(pid):
                    self.down[name] = round(time.monotonic() - self.t0, 3)
                    del left[name]
            if not dumped and left and time.monotonic() - self.t0 > DUMP_AT_S:
                dumped = True
                for pid in left.values():
                    try:
                        os.kill(pid, signal.SIGUSR1)
                    except ProcessLookupError:
                        pass
            time.sleep(POLL_S)


def _wait_ready(log: Path, p: subprocess.Popen[bytes], timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and p.poll() is None:
        try:
            if "graph ready" in log.read_text(errors="replace"):
                return True
        except OSError:
            pass
        time.sleep(0.02)
    return False


def _kernel_waits(pid: int) -> list[str]:
    """Where each thread of ``pid`` waits in the kernel (/proc wchan): a hung launcher's clue."""
    out = []
    for task in sorted(Path(f"/proc/{pid}/task").glob("*")):
        try:
            comm = (task / "comm").read_text().strip()
            out.append(f"{task.name} {comm}: {(task / 'wchan').read_text().strip()}")
        except OSError:
            pass
    return out


def _kill_all(p: subprocess.Popen[bytes]) -> None:
    for pid in node_children(p.pid).values():
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    p.kill()
    p.wait()


def _stop_launch(p: subprocess.Popen[bytes]) -> None:
    """An orderly stop of a launch (SIGINT to its process group: the launcher stops its nodes
    and releases its domain lease), killed if it is not down within STOP_GRACE_S."""
    if p.poll() is not None:
        return
    try:
        os.killpg(p.pid, signal.SIGINT)
        p.wait(STOP_GRACE_S)
    except (ProcessLookupError, subprocess.TimeoutExpired):
        _kill_all(p)


def _exit_on_signal(signum: int, _frame: object) -> None:
    """SIGTERM / SIGHUP end the campaign like Ctrl-C: through the ``finally`` clauses that stop
    the current launch and the busy loops (the default action would orphan them)."""
    raise SystemExit(128 + signum)


def _launcher_lines(out: str) -> tuple[dict[str, int | None], str, list[str]]:
    """exit codes, the FAILED line and the "stopping:" lines of a launch's output."""
    codes: dict[str, int | None] = {}
    m = re.search(r"^exit codes: (.*)$", out, re.M)
    if m:
        for item in m.group(1).split(", "):
            k, _, v = item.partition("=")
            codes[k.strip()] = None if v in ("None", "") else int(v)
    failed = re.search(r"^FAILED:     (.*)$", out, re.M)
    stops = re.findall(r"^stopping:   (.*)$", out, re.M)
    return codes, failed.group(1) if failed else "", stops


def _fatal_lines(logs: Path, out: str) -> list[str]:
    lines = [f"launcher: {ln}" for ln in out.splitlines() if FATAL.search(ln)]
    for log in sorted(logs.glob("*.log")):
        text = log.read_text(errors="replace")
        lines += [f"{log.stem}: {ln}" for ln in text.splitlines() if FATAL.search(ln)]
    return lines


STOP_PHASES = ("signal", "stopping", "on_shutdown_done", "exit")


def _stop_phases(logs: Path, t_stop_epoch: float) -> dict[str, dict[str, float]]:
    """node -> its stop phases (``HEV_ECMS_STARTUP_TRACE`` lines: the first signal, the loop
    left, on_shutdown done, the exit call) in s after the stop."""
    out: dict[str, dict[str, float]] = {}
    for log in sorted(logs.glob("*_node.log")):
        got: dict[str, float] = {}
        for m in re.finditer(
            r"^startup-trace: (\w+) ([0-9.]+)", log.read_text(errors="replace"), re.M
        ):
            if m.group(1) in STOP_PHASES:
                got[m.group(1)] = round(float(m.group(2)) - t_stop_epoch, 3)
        out[log.stem] = got
    return out


def one_run(
    i: int,
    kind: str,
    rng: random.Random,
    *,
    bag: Path,
    work: Path,
    env: Mapping[str, str],
    executor: str,
    stop_window_s: float,
    lost_bound_s: float,
    targets: Sequence[str] = ALL_NODES,
) -> Outcome:
    target = rng.choice(list(targets)) if kind == "sigkill" else None
    o = Outcome(i, kind, target, executor, round(rng.uniform(0.0, stop_window_s), 3))
    record, logs = work / "rec", work / "logs"
    argv = [
        str(Path(sys.executable).parent / "hev-ecms"),
        "launch",
        *("--bag", str(bag), "--horizon", str(HORIZON_S)),
        *("--record", str(record), "--log-dir", str(logs)),
    ]
    t0 = time.monotonic()
    p = subprocess.Popen(
        argv,
        env=dict(env),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    out_chunks: list[bytes] = []
    reader = threading.Thread(target=lambda: out_chunks.append(p.stdout.read()), daemon=True)  # type: ignore[union-attr]
    reader.start()
    try:
        if not _wait_ready(logs / "replay_node.log", p, RUN_TIMEOUT_S):
            o.hung = p.poll() is None
            o.failed_start = True
            raise _Skip
        time.sleep(o.stop_after_s)
        pids = node_children(p.pid)
        if "replay_node" not in pids or not _alive(pids["replay_node"]):
            o.ended_before_stop = True
            raise _Skip
        t_stop = time.monotonic()
        t_stop_epoch = o.stop_epoch_s = time.time()
        watch = DownWatch({n: pid for n, pid in pids.items() if n != target}, t_stop)
        watch.start()
        if kind == "sigint":
            os.killpg(p.pid, signal.SIGINT)
        else:
            os.kill(pids[str(target)], signal.SIGKILL)
        try:
            p.wait(RUN_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            o.hung = True
            o.fatal.extend(f"launcher waits: {w}" for w in _kernel_waits(p.pid))
            _kill_all(p)
        watch.stop.set()
        watch.join()
        o.down_s = watch.down
        reader.join(10)
        o.recording = check_recording(
            record,
            recorder_killed=target == RECORDER,
            t_stop_epoch=t_stop_epoch,
            lost_bound_s=lost_bound_s,
            killed=target,
        )
    except _Skip:
        if p.poll() is None:
            _kill_all(p)
        reader.join(10)
    except BaseException:  # the benchmark itself is stopped: the launch goes with it
        _stop_launch(p)
        raise
    o.launcher_rc = p.returncode
    out = b"".join(out_chunks).decode(errors="replace")
    o.codes, o.failed_line, o.escalations = _launcher_lines(out)
    o.fatal += _fatal_lines(logs, out) if logs.exists() else []
    if o.stop_epoch_s is not None:
        o.phases = _stop_phases(logs, o.stop_epoch_s)
    o.wall_s = round(time.monotonic() - t0, 2)
    o.load1 = os.getloadavg()[0]
    if not (o.ended_before_stop or o.failed_start):
        o.abnormal = classify(o)
    if o.abnormal:  # keep what explains it
        keep = work.parent / "runs" / f"{executor}_{i:04d}_{kind}"
        keep.mkdir(parents=True, exist_ok=True)
        (keep / "launcher.out").write_text(out)
        if logs.exists():
            shutil.copytree(logs, keep / "logs", dirs_exist_ok=True)
    shutil.rmtree(record, ignore_errors=True)
    shutil.rmtree(logs, ignore_errors=True)
    return o


class _Skip(Exception):
    """The run cannot be stopped as planned (it ended, or never got ready)."""


def _busy() -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, "-c", "while True: pass"])


def _recorder_periods() -> tuple[float, float]:
    """recorder_node's flush and take periods (s), from config/nodes.yaml."""
    from hev_ecms_ros.nodes.params import node_defaults

    p = node_defaults(RECORDER)
    return float(p["flush_period_s"]), float(p["take_period_s"])


def summarize(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The table of a campaign's runs (``runs.jsonl`` rows): per executor and kind."""
    lines = []
    for ex in sorted({r["executor"] for r in rows}):
        for kind in ("sigint", "sigkill"):
            rs = [r for r in rows if r["executor"] == ex and r["kind"] == kind]
            if not rs:
                continue
            judged = [r for r in rs if not (r["ended_before_stop"] or r.get("failed_start", False))]
            bad = [r for r in judged if r["abnormal"]]
            classes: dict[str, int] = {}
            for r in bad:
                for c in {w.split(":")[0] for w in r["abnormal"]}:
                    classes[c] = classes.get(c, 0) + 1
            downs = sorted(
                max((v for v in r["down_s"].values() if v is not None), default=0.0) for r in judged
            )
            loads = sorted(r["load1"] for r in judged)
            lost = [
                r["recording"]["lost_s"]
                for r in judged
                if r["recording"] and r["recording"]["lost_s"] is not None
            ]
            targets: dict[str, int] = {}
            for r in judged:
                if r["target"]:
                    targets[r["target"]] = targets.get(r["target"], 0) + 1
            lines.append(
                f"{ex:6s} {kind:7s} runs {len(rs)}, judged {len(judged)}, abnormal {len(bad)} "
                f"{classes or ''}; slowest node down: median {_q(downs, 0.5)} s, max "
                f"{_q(downs, 1.0)} s; load1 {_q(loads, 0.0)}-{_q(loads, 1.0)} "
                f"(median {_q(loads, 0.5)})"
                + (f"; targets {targets}" if targets else "")
                + (f"; recorder lost {min(lost):.3f}-{max(lost):.3f} s" if lost else "")
            )
            for r in bad[:10]:
                lines.append(
                    f"    run {r['run']} ({r['target'] or 'sigint'}): "
                    + "; ".join(r["abnormal"][:3])
                )
    return lines


def _q(xs: Sequence[float], q: float) -> str:
    if not xs:
        return "-"
    return f"{xs[min(len(xs) - 1, int(q * (len(xs) - 1) + 0.5))]:.2f}"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m benchmarks stops")
    ap.add_argument("--launches", type=int, default=200, help="runs per kind (default 200)")
    ap.add_argument("--busy", type=int, default=2, help="busy-loop processes beside (default 2)")
    ap.add_argument("--executor", choices=("events", "single"), default="events")
    ap.add_argument("--kinds", default="sigint,sigkill", help="comma-separated: sigint,sigkill")
    ap.add_argument("--targets", default=",".join(ALL_NODES), help="nodes a SIGKILL may hit")
    ap.add_argument("--seed", type=int, default=0, help="seed of the stop times and targets")
    ap.add_argument("--stop-window-s", type=float, default=2.0, help="stop within this after ready")
    ap.add_argument("--out", default=None, help="runs.jsonl and the abnormal runs' logs here")
    ap.add_argument(
        "--summarize", nargs="*", default=None, help="only print the table of these runs.jsonl"
    )
    args = ap.parse_args(argv or [])
    if args.summarize is not None:
        rows = [
            json.loads(ln) for f in args.summarize for ln in Path(f).read_text().splitlines() if ln
        ]
        print("\n".join(summarize(rows)))
        return
    kinds = [k for k in args.kinds.split(",") if k]
    if not set(kinds) <= {"sigint", "sigkill"} or not kinds:
        raise SystemExit(f"--kinds: sigint and/or sigkill, got {args.kinds!r}")
    targets = [t for t in args.targets.split(",") if t]
    if not targets or not set(targets) <= set(ALL_NODES):
        raise SystemExit(f"--targets: nodes of {', '.join(ALL_NODES)}, got {args.targets!r}")
    from hev_ecms_ros.bag.gnss import bag_cycle, write_gnss_bag

    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench_stops_"))
    out.mkdir(parents=True, exist_ok=True)
    bag = out / "bag"
    if not (bag / "metadata.yaml").exists():
        write_gnss_bag(bag_cycle("scenario1"), bag)
    flush_s, take_s = _recorder_periods()
    env = dict(os.environ)
    env.pop("ROS_DOMAIN_ID", None)  # the launcher leases a verified free one
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["HEV_ECMS_EXECUTOR"] = args.executor
    env["HEV_ECMS_STARTUP_TRACE"] = "1"  # each node's stop phases in its log (_stop_phases)
    env["PYTHONUNBUFFERED"] = "1"  # a launcher killed as hung keeps what it printed
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _exit_on_signal)
    busy = [_busy() for _ in range(args.busy)]
    rows: list[dict[str, Any]] = []
    jsonl = out / "runs.jsonl"
    print(
        f"  {args.executor}: {args.launches} x {kinds}, {args.busy} busy loops, seed {args.seed}, "
        f"bag {bag}, runs -> {jsonl}",
        flush=True,
    )
    try:
        for i in range(args.launches * len(kinds)):
            kind = kinds[i % len(kinds)]
            rng = random.Random(args.seed * 1_000_003 + i)
            work = out / "work"
            work.mkdir(exist_ok=True)
            o = one_run(
                i,
                kind,
                rng,
                bag=bag,
                work=work,
                env=env,
                executor=args.executor,
                stop_window_s=args.stop_window_s,
                lost_bound_s=flush_s + take_s + KILL_MARGIN_S,
                targets=targets,
            )
            row = asdict(o)
            rows.append(row)
            with jsonl.open("a", encoding="utf-8") as fh:
                fh.write(json.dumps(row) + "\n")
            state = (
                "ended before the stop"
                if o.ended_before_stop
                else "the graph never got ready (not judged)"
                if o.failed_start
                else ("ABNORMAL: " + "; ".join(o.abnormal) if o.abnormal else "clean")
            )
            print(
                f"  run {i} {kind} {o.target or ''} +{o.stop_after_s:.2f} s: {state} "
                f"(wall {o.wall_s:.1f} s, load1 {o.load1:.1f})",
                flush=True,
            )
    finally:
        for b in busy:
            b.kill()
            b.wait()
        print("\n".join(summarize(rows)), flush=True)  # the runs done, also when interrupted


if __name__ == "__main__":
    main()
