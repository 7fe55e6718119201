"""Soak benchmark: a day-long drive through the lock-step graph, memory and CPU per node over
time. ``python -m benchmarks soak [--hours 24] [--seed S] [--period-s 1] [--out DIR]
[--one-file] [--compose] [--rate R]``; ``python -m benchmarks soak --report DIR``: the figures
of the run kept in DIR.

* the drive: ``core.cycles.long_drive.long_drive(hours, seed)`` (WLTC3b, NEDC and JN10-15 in
  turn on the closed road; deterministic), written as a GNSS bag (``bag.gnss``);
* the graph: ``hev-ecms launch`` in lock-step with H = 900 s, recorded with the sim time as log
  time (``--sim-time-log``) and split every 3600 s of it (``--max-bag-duration``): a file per
  drive hour, as a drive recorded in real time is split (``--one-file``: no split);
  ``--rate R``: a timed replay at R x real time instead (``launch --rate``; ``--rate 1``: the
  drive at real time, so every timer of the graph, the heap trims included, fires as often as
  onboard);
* ``--compose``: the graph as one process (``launch --compose``, hev_ecms_ros.nodes.container)
  instead of one per node; its figures are the ``container`` row;
* sampling: every ``period_s`` of wall time, the resident set (``VmRSS`` of
  /proc/<pid>/status), the proportional set size (``Pss`` of /proc/<pid>/smaps_rollup: the
  pages shared between the node processes, the libraries' code above all, divided among
  them, so the sum over processes is what the graph holds) and the user+system CPU time
  (/proc/<pid>/stat) of every node process;
  the wall time of each sample is mapped to drive time through the publish times (the
  sender's system clock) of /hev/demand in the recording;
* progress: every PROGRESS_S of wall time the samples so far are saved (``samples.json`` in the
  output directory) and one line printed (recording files so far = drive hours reached), so a
  run cut short still gives its figures with ``--report DIR`` (the recording read up to its
  last flush);
* figures per node: RSS after the warm-up (the first drive hour) and at the end, the growth
  after the warm-up (last - first, and the range), CPU per sample in each drive hour (ms of CPU
  per demand sample: first hour, last hour, min and max over the hours);
* the drive: samples played and answered (every per-sample topic, one message per sample),
  SoC range (against the battery window of config/vehicle.yaml) and terminal SoC (against
  the initial SoC of config/scenario.yaml, the charge-sustaining target), the β updates by
  outcome (``core.ems.beta.update_outcome`` of the ecms node's ``update_note`` on
  /diagnostics) and those whose solve found no bracket inside ``ecms.beta_limits``: the SoC
  window bound them (``core.ems.beta.window_binds``) or their prediction was flagged invalid
  (either keeps the previous β̂), else unexplained;
  the recording's files.

Nothing is asserted; the figures are printed (docs/reliability.md, "Soak")."""

from __future__ import annotations

import argparse
import itertools
import json
import os
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hev_ecms_ros import topics
from hev_ecms_ros.graph import CONTAINER
from hev_ecms_ros.launcher import ALL_NODES

NODES = (*ALL_NODES, CONTAINER)  # the processes of either layout

WARMUP_H = 1.0  # drive hours before the "after warm-up" RSS (a quarter of a shorter drive)
SPLIT_S = 3600  # --max-bag-duration of the recording: log time is sim time, a file per drive h
PROGRESS_S = 60.0  # wall s between progress lines (and saves of the samples)
RUN_FILE = "soak.json"  # in --out: the drive's hours and samples
SAMPLES_FILE = "samples.json"  # in --out: RSS/CPU samples per node, saved as the run goes


@dataclass
class ProcSeries:
    """One node's samples: wall time (epoch s), RSS (bytes), CPU (s)."""

    wall: list[float] = field(default_factory=list)
    rss: list[float] = field(default_factory=list)
    pss: list[float] = field(default_factory=list)
    cpu: list[float] = field(default_factory=list)


class ProcSampler(threading.Thread):
    """Samples RSS and CPU of this process's node children every ``period_s``."""

    def __init__(
        self,
        period_s: float,
        save: Path | None = None,
        rec: Path | None = None,
        composed: bool = False,
    ) -> None:
        super().__init__(daemon=True)
        self.period = period_s
        self.composed = composed  # the graph is one process (launch --compose)
        self.save = save  # samples.json, rewritten every PROGRESS_S
        self.rec = rec  # the recording (its file count is the drive hour reached)
        self.t0 = time.monotonic()
        self.stop = threading.Event()
        self.tick = os.sysconf("SC_CLK_TCK")
        self.pids: dict[int, str] = {}
        self.series: dict[str, ProcSeries] = {n: ProcSeries() for n in NODES}

    def _scan(self, me: int) -> None:
        for d in Path("/proc").iterdir():
            if not d.name.isdigit() or int(d.name) in self.pids:
                continue
            try:
                stat = (d / "stat").read_text()
                if int(stat[stat.rindex(")") + 2 :].split()[1]) != me:
                    continue
                argv = (d / "cmdline").read_bytes().decode(errors="replace").split("\0")
            except (OSError, ValueError, IndexError):
                continue
            # the executable's name (a console script: the interpreter's first argument; or
            # ``python -m hev_ecms_ros.nodes.entry NODE``), not a node named in its arguments
            name = next((Path(a).name for a in argv[:4] if Path(a).name in NODES), None)
            if name is not None:
                self.pids[int(d.name)] = name

    def _sample(self, pid: int, name: str, now: float) -> None:
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
            status = Path(f"/proc/{pid}/status").read_text()
        except OSError:
            return
        fields = stat[stat.rindex(")") + 2 :].split()
        rss_kb = next(
            (int(ln.split()[1]) for ln in status.splitlines() if ln.startswith("VmRSS:")), 0
        )
        if rss_kb == 0:  # exited (a zombie has no resident set)
            return
        try:
            rollup = Path(f"/proc/{pid}/smaps_rollup").read_text()
        except OSError:
            rollup = ""
        pss_kb = next((int(x.split()[1]) for x in rollup.splitlines() if x.startswith("Pss:")), 0)
        s = self.series[name]
        s.wall.append(now)
        s.rss.append(rss_kb * 1024.0)
        s.pss.append(pss_kb * 1024.0)
        s.cpu.append((int(fields[11]) + int(fields[12])) / self.tick)

    def progress(self) -> None:
        """Save the samples so far and print one line: a run cut short keeps its figures
        (``--report DIR``)."""
        if self.save is not None:
            tmp = self.save.with_suffix(".tmp")
            tmp.write_text(json.dumps({n: vars(s) for n, s in self.series.items()}), "utf-8")
            tmp.replace(self.save)
        files = len(list(self.rec.glob("*.mcap"))) if self.rec and self.rec.is_dir() else 0
        rss = " ".join(
            f"{n.removesuffix('_node')} {s.rss[-1] / 2**20:.1f}"
            for n, s in self.series.items()
            if s.rss
        )
        print(
            f"  progress: {time.monotonic() - self.t0:.0f} s wall, {files} recording files, "
            f"RSS MB {rss or '-'}",
            flush=True,
        )

    def run(self) -> None:
        me = os.getpid()
        next_progress = time.monotonic() + PROGRESS_S
        while not self.stop.is_set():
            if len(self.pids) < len(ALL_NODES) and CONTAINER not in self.pids.values():
                self._scan(me)
            now = time.time()
            for pid, name in list(self.pids.items()):
                self._sample(pid, name, now)
            if time.monotonic() >= next_progress:
                next_progress += PROGRESS_S
                self.progress()
            self.stop.wait(self.period)
        self.progress()


@dataclass
class Recorded:
    """What the report reads from the recording, in one pass over it."""

    wall: np.ndarray  # publish wall time s of each /hev/demand (the sender's system clock)
    drive: np.ndarray  # its drive time s, from the first sample
    soc: np.ndarray  # SoC after each sample (/hev/fuel), in sample order
    updates: list[dict[str, str]]  # the ecms node's report of each β update


def _read_recording(rec: Path) -> Recorded:
    """/hev/demand (publish time against drive time: the recorder's log time is the sim time
    here, see ``run_soak``), /hev/fuel (SoC) and the ecms node's /diagnostics: its report of
    each β update, one per update index (the report published at the update; the heartbeats
    after it repeat it)."""
    from hev_ecms_ros.bag.reader import BagReader
    from hev_ecms_ros.codec import FUEL_COLUMNS, unpack_demand_sample, unpack_sample

    wall, drive, fuel = [], [], []
    seen: dict[str, dict[str, str]] = {}
    wanted = [topics.DEMAND.name, topics.FUEL.name, topics.DIAGNOSTICS.name]
    for raw, msg in BagReader(rec).decoded(wanted):
        if raw.topic == topics.DEMAND.name:
            wall.append(raw.publish_time_ns * 1e-9)
            drive.append(unpack_demand_sample(msg)[1])
        elif raw.topic == topics.FUEL.name:
            fuel.append(unpack_sample(msg, FUEL_COLUMNS))
        else:
            for st in msg.status:
                if str(st.name) != "ecms_node":
                    continue
                kv = {x.key: x.value for x in st.values}
                j = kv.get("update_index")
                if j is not None and j not in seen:
                    seen[j] = kv
    w, d = np.asarray(wall), np.asarray(drive)
    order = np.argsort(w, kind="stable")
    f = np.asarray(fuel).reshape(-1, len(FUEL_COLUMNS))
    return Recorded(
        w[order],
        d[order] - d.min(),
        np.asarray(f[np.argsort(f[:, 0], kind="stable"), 3]),
        [seen[j] for j in sorted(seen, key=int)],
    )


@dataclass(frozen=True)
class UpdateTally:
    """The β updates of a run by outcome (``core.ems.beta.update_outcome`` of each
    ``update_note``), and the updates whose solve found no bracket inside the limits."""

    total: int
    by_outcome: dict[str, list[str]]  # outcome -> the update indices, in order
    no_bracket: list[str]  # the updates whose note has a solve without a bracket
    clipped: list[str]  # eq. 25's β clipped to the limits

    def of(self, outcome: str) -> list[str]:
        return self.by_outcome.get(outcome, [])


def tally_updates(updates: list[dict[str, str]]) -> UpdateTally:
    from hev_ecms_ros.core.ems.beta import NOTE_NO_BRACKET, update_outcome

    by: dict[str, list[str]] = {}
    hits, clipped = [], []
    for u in updates:
        note, j = u.get("update_note", ""), u.get("update_index", "?")
        by.setdefault(update_outcome(note), []).append(j)
        if NOTE_NO_BRACKET in note:
            hits.append(j)
        if "clipped" in note:
            clipped.append(j)
    return UpdateTally(len(updates), by, hits, clipped)


def update_lines(updates: list[dict[str, str]]) -> list[str]:
    """The report's lines on the β updates: the count of each outcome, then the updates
    without a bracket: those the SoC window bound or whose prediction was flagged invalid
    (both keep the previous β̂, the ecms node says so), and the rest (β̂ at the limit that came
    closest on a valid prediction, or a note no outcome reads): unexplained."""
    from hev_ecms_ros.core.ems.beta import INVALID_NO_FIT_KEPT, UNRECOGNISED, WINDOW_BINDS_KEPT

    t = tally_updates(updates)
    outcomes = ", ".join(f"{k} {len(v)}" for k, v in t.by_outcome.items())
    binds = [j for j in t.no_bracket if j in t.of(WINDOW_BINDS_KEPT)]
    invalid = [j for j in t.no_bracket if j in t.of(INVALID_NO_FIT_KEPT)]
    unexplained = [j for j in t.no_bracket if j not in binds and j not in invalid]
    unread = t.of(UNRECOGNISED)
    return [
        f"beta updates: {t.total} ({outcomes or 'none'})",
        f"no bracket inside the limits at {len(t.no_bracket)} (updates "
        f"{', '.join(t.no_bracket) or '-'}), of them {len(binds)} where the SoC window binds "
        f"and {len(invalid)} on a prediction flagged invalid (previous beta_hat kept), "
        f"{len(unexplained)} unexplained ({', '.join(unexplained) or '-'}); eq. 25 clipped at "
        f"{len(t.clipped)}; notes no outcome reads: {len(unread)} ({', '.join(unread) or '-'})",
    ]


def _mb(x: float) -> str:
    return f"{x / 2**20:6.1f}"


def report(
    series: dict[str, ProcSeries],
    rec: Path,
    hours: float,
    n_samples: int,
    composed: bool = False,
) -> None:
    """The figures of a run from its samples and its recording, complete or not (a run cut
    short: up to the recording's last flush)."""
    from hev_ecms_ros.bag.reader import BagReader
    from hev_ecms_ros.core.powertrain import load_vehicle_params
    from hev_ecms_ros.core.scenario import load_scenario_config

    got = _read_recording(rec)
    wall, drive = got.wall, got.drive
    r = BagReader(rec)
    counts = {t.name: t.message_count for t in r.topics.values()}
    reached_h = (drive[-1] - drive[0]) / 3600.0
    played = counts.get(topics.DEMAND.name, 0)
    complete = played >= n_samples
    expected = n_samples if complete else played
    lost = {t.name: expected - counts.get(t.name, 0) for t in topics.PER_SAMPLE}
    lost = {k: v for k, v in lost.items() if v}
    print(
        f"  drive: {hours:g} h, {n_samples} samples; "
        + ("all played" if complete else f"CUT SHORT at {reached_h:.2f} h ({played} samples)")
        + f"; replay {wall[-1] - wall[0]:.0f} s of wall "
        f"({(drive[-1] - drive[0]) / max(wall[-1] - wall[0], 1e-9):.0f}x real time)"
    )
    print(
        f"  messages: {'none lost' if not lost else f'LOST {lost}'} "
        f"(every per-sample topic against {expected} samples"
        f"{'' if complete else ' recorded so far'}); recording "
        f"{len(r.files)} files, {sum(f.stat().st_size for f in r.files) / 2**20:.1f} MiB, "
        f"{'complete' if r.complete else 'INCOMPLETE: ' + '; '.join(r.problems())}"
    )
    soc = got.soc
    lo, hi = (lambda b: (b.soc_min, b.soc_max))(load_vehicle_params().battery)
    target = load_scenario_config().initial_soc
    inside = bool(np.all((soc >= lo) & (soc <= hi)))
    print(
        f"  SoC: {100 * soc.min():.2f}-{100 * soc.max():.2f} % "
        f"({'inside' if inside else 'OUTSIDE'} the {100 * lo:g}-{100 * hi:g} % window), terminal "
        f"{100 * soc[-1]:.2f} % ({100 * (soc[-1] - target):+.2f} pp from the {100 * target:g} % "
        "target)"
    )
    for line in update_lines(got.updates):
        print(f"  {line}")
    edges = np.arange(0.0, np.floor(reached_h + 1e-6) + 1e-9, 1.0)
    print(
        "  per node: RSS MB after warm-up (drive h 1) -> end, growth after warm-up "
        "(end - first; min..max); CPU ms per sample by drive hour (h1, last, min..max)"
    )
    total_first = total_end = pss_first = pss_end = 0.0
    for name in NODES:
        s = series[name]
        if len(s.wall) < 2:
            if (name == CONTAINER) == composed:  # a process of this layout
                print(f"  {name:15s} no samples")
            continue
        t = np.interp(np.asarray(s.wall), wall, drive, left=np.nan, right=np.nan) / 3600.0
        rss, cpu = np.asarray(s.rss), np.asarray(s.cpu)
        after = np.flatnonzero(t >= min(WARMUP_H, hours / 4.0))
        if after.size == 0:
            print(f"  {name:15s} no samples after the warm-up")
            continue
        a = rss[after]
        total_first += a[0]
        total_end += a[-1]
        p = np.asarray(s.pss)[after] if len(s.pss) == len(s.rss) else np.zeros(after.size)
        pss_first += p[0]
        pss_end += p[-1]
        per_hour = []
        for h0, h1 in itertools.pairwise(edges):
            k = np.flatnonzero((t >= h0) & (t < h1))
            if k.size >= 2:
                # demand samples in the span, from the recording
                nd = np.count_nonzero((drive >= t[k[0]] * 3600.0) & (drive < t[k[-1]] * 3600.0))
                if nd > 0:
                    per_hour.append(1000.0 * (cpu[k[-1]] - cpu[k[0]]) / nd)
        ph = np.asarray(per_hour)
        cpu_txt = f"{ph[0]:.3f}, {ph[-1]:.3f}, {ph.min():.3f}..{ph.max():.3f}" if ph.size else "n/a"
        print(
            f"  {name:15s} RSS {_mb(a[0])} -> {_mb(a[-1])}  growth {(a[-1] - a[0]) / 2**20:+5.1f} "
            f"({_mb(a.min())}..{_mb(a.max())}) over {t[after[-1]] - t[after[0]]:.1f} h  "
            f"PSS {_mb(p[0])} -> {_mb(p[-1])}  CPU/sample {cpu_txt}  total CPU {cpu[-1]:.0f} s"
        )
    layout = "one process (--compose)" if composed else "one process per node"
    print(
        f"  all nodes ({layout}): RSS {_mb(total_first)} -> {_mb(total_end)} MB, "
        f"PSS {_mb(pss_first)} -> {_mb(pss_end)} MB"
    )


def _load_run(out: Path) -> tuple[dict[str, Any], dict[str, ProcSeries]]:
    run = json.loads((out / RUN_FILE).read_text(encoding="utf-8"))
    raw = json.loads((out / SAMPLES_FILE).read_text(encoding="utf-8"))
    return run, {n: ProcSeries(**raw.get(n, {})) for n in NODES}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m benchmarks soak")
    ap.add_argument("--hours", type=float, default=24.0, help="drive length in h (default 24)")
    ap.add_argument("--seed", type=int, default=None, help="closed-road seed (scenario.yaml's)")
    ap.add_argument("--period-s", type=float, default=1.0, help="RSS/CPU sampling period, wall s")
    ap.add_argument("--out", default=None, help="keep the bag, recording, samples and logs here")
    ap.add_argument(
        "--one-file",
        action="store_true",
        help="record the drive into one file (default: a file per drive hour)",
    )
    ap.add_argument(
        "--compose", action="store_true", help="the graph in one process (launch --compose)"
    )
    ap.add_argument(
        "--rate",
        type=float,
        default=None,
        metavar="R",
        help="timed replay at R x real time (default: lock-step, as fast as the graph goes)",
    )
    ap.add_argument(
        "--report",
        metavar="DIR",
        default=None,
        help="only print the figures of the run kept in DIR (--out), finished or cut short",
    )
    args = ap.parse_args(argv or [])
    if args.rate is not None and not args.rate > 0:
        ap.error(f"--rate must be > 0 (got {args.rate:g})")
    if not args.hours > 0:
        ap.error(f"--hours must be > 0 (got {args.hours:g})")
    if args.report is not None:
        out = Path(args.report)
        run, series = _load_run(out)
        composed = bool(run.get("compose", False))
        report(series, out / "recording", float(run["hours"]), int(run["samples"]), composed)
        return
    run_soak(args)


def run_soak(args: argparse.Namespace) -> None:
    from hev_ecms_ros.bag.gnss import write_gnss_bag
    from hev_ecms_ros.core.cycles.long_drive import long_drive
    from hev_ecms_ros.launch_options import LaunchOptions
    from hev_ecms_ros.launcher import launch

    t = time.perf_counter()
    try:
        cycle = long_drive(args.hours, args.seed)
    except ValueError as e:  # a drive too short for the closed road's hills, a bad seed
        raise SystemExit(f"python -m benchmarks soak: --hours {args.hours:g}: {e}") from None
    tmp = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench_soak_"))
    tmp.mkdir(parents=True, exist_ok=True)
    bag = write_gnss_bag(cycle, tmp / "bag")
    print(
        f"  bag: {cycle.name}, {cycle.time.size} samples, {cycle.distance / 1e3:.0f} km, "
        f"written in {time.perf_counter() - t:.1f} s ({bag})"
    )
    split = [] if args.one_file else ["--max-bag-duration", str(float(SPLIT_S))]
    (tmp / RUN_FILE).write_text(
        json.dumps(
            {
                "hours": args.hours,
                "samples": int(cycle.time.size),
                "split": split,
                "compose": bool(args.compose),
                "rate": args.rate,
            }
        ),
        encoding="utf-8",
    )
    rec = tmp / "recording"
    sampler = ProcSampler(args.period_s, tmp / SAMPLES_FILE, rec, args.compose)
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}  # launch leases one
    sampler.start()
    t = time.perf_counter()
    res = launch(
        LaunchOptions(
            bag=bag,
            horizon_s=900.0,
            lockstep=args.rate is None,
            rate=1.0 if args.rate is None else args.rate,
            record=rec,
            env=env,
            log_dir=tmp / "logs",
            sim_time_log=True,
            # a long run on a loaded machine: no bound on the whole run
            node_args={
                "replay_node": ["--lockstep-timeout-s", "300"] if args.rate is None else [],
                "recorder_node": split,
            },
            compose=args.compose,
        )
    )
    wall = time.perf_counter() - t
    sampler.stop.set()
    sampler.join()
    print(
        f"  launch: {wall:.0f} s, exit codes {res.returncodes}, "
        f"{'ok' if res.ok else 'FAILED: ' + str(res.failure)} (logs {tmp / 'logs'})"
    )
    if not rec.is_dir() or not any(rec.glob("*.mcap")):
        print("  no recording: nothing to report")
        return
    report(sampler.series, rec, args.hours, cycle.time.size, args.compose)


if __name__ == "__main__":
    main()
