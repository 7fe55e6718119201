"""Sweeps on Dask LocalClusters of 1 and 2 workers: the same table, resume, failed cells.

References: ``evaluate.evaluate_case`` run in this process (its own sequential loop) for the same
cycle, strategies, horizon and seeds gives the rows the workers must reproduce; the ``csv``
module reads what the sweep wrote. Tiny spec: a 100 s CSV cycle, ``predictive`` (stochastic) and
``aecms`` (deterministic), H = 60 s, 2 seeds, and cells that must fail: a CSV that does not
parse (recorded without a worker) and a vehicle whose 1 mAh battery passes the loader but
makes every run fail on the worker (the SoC leaves [0, 1]; DP finds no admissible path).
"""

from __future__ import annotations

import csv
import math
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from hev_ecms_ros.commands.sweep import load_case
from hev_ecms_ros.core import evaluate as ev
from hev_ecms_ros.core import sweep
from hev_ecms_ros.core.cycle_predictor import CyclePredictor
from hev_ecms_ros.core.powertrain import Powertrain, load_vehicle_params

pytestmark = pytest.mark.slow  # Dask clusters of worker processes

TRIP = "time_s,speed_kmh\n0,0\n20,40\n60,40\n80,0\n100,0\n"
BROKEN = "time_s,speed_kmh\n0,0\n1,abc\n2,3\n"
TINY = 0.001  # Ah: accepted by the loader (> 0), every run fails


@pytest.fixture(scope="module")
def spec(tmp_path_factory: pytest.TempPathFactory) -> sweep.SweepSpec:
    d = tmp_path_factory.mktemp("spec")
    (d / "trip.csv").write_text(TRIP, encoding="utf-8")
    (d / "broken.csv").write_text(BROKEN, encoding="utf-8")
    data = {
        "cycles": ["trip.csv", "broken.csv"],
        "strategies": ["predictive", "aecms"],
        "horizons": [60],
        "seeds": 2,
        "vehicle": [{}, {"battery.capacity_ah": TINY}],
    }
    return sweep.parse_spec(data, d)


def _client(n: int) -> Iterator[Any]:
    with sweep.dask_client(workers=n) as client:
        yield client


@pytest.fixture(scope="module")
def one_worker() -> Iterator[Any]:
    yield from _client(1)


@pytest.fixture(scope="module")
def two_workers() -> Iterator[Any]:
    yield from _client(2)


def _read(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(fh))


def _deterministic(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [{k: v for k, v in r.items() if k not in sweep.TIMING_COLUMNS} for r in rows]


@pytest.fixture(scope="module")
def runs(
    spec: sweep.SweepSpec,
    one_worker: Any,
    two_workers: Any,
    tmp_path_factory: pytest.TempPathFactory,
) -> dict[int, tuple[sweep.SweepRun, Path]]:
    out = {}
    for n, client in ((1, one_worker), (2, two_workers)):
        d = tmp_path_factory.mktemp(f"out{n}")
        plan = sweep.make_plan(spec, load_case)
        r = sweep.run_sweep(plan, d, client=client, progress=False)
        sweep.write_outputs(r, d)
        out[n] = (r, d)
    return out


def test_same_table_with_one_and_two_workers(runs: dict[int, tuple[sweep.SweepRun, Path]]) -> None:
    (r1, d1), (r2, d2) = runs[1], runs[2]
    t1, t2 = _read(d1 / "sweep.csv"), _read(d2 / "sweep.csv")
    assert _deterministic(t1) == _deterministic(t2)
    assert _read(d1 / "sweep_updates.csv") == _read(d2 / "sweep_updates.csv")
    # per case x vehicle: 2 references, predictive 2 seeds, aecms once (deterministic); the
    # broken file: references and first seeds only (its further seeds are never asked for)
    ok_trip = [r for r in t1 if r["cycle"] == "trip" and r["vehicle"] == "base"]
    assert [(r["strategy"], r["seed_index"]) for r in ok_trip] == [
        ("ecms-opt", ""),
        ("dp", ""),
        ("predictive", "0"),
        ("predictive", "1"),
        ("aecms", ""),
    ]
    assert all(r["status"] == "ok" for r in ok_trip)
    assert [r["stochastic"] for r in ok_trip] == ["False", "False", "True", "True", "False"]
    assert ok_trip[2]["predictor_base_seed"] != ok_trip[3]["predictor_base_seed"]
    assert r1.ran == r2.ran == len(t1) - 8  # the broken file's 8 cells never reach a worker
    assert "## Failed runs" in (d1 / "sweep.md").read_text(encoding="utf-8")


def test_rows_equal_evaluate_in_this_process(
    spec: sweep.SweepSpec, runs: dict[int, tuple[sweep.SweepRun, Path]]
) -> None:
    """The workers' rows of the base vehicle are what ``evaluate_case`` computes here."""
    rows = [
        r
        for r in _read(runs[2][1] / "sweep.csv")
        if r["cycle"] == "trip" and r["vehicle"] == "base"
    ]
    pt = Powertrain(load_vehicle_params())
    case = load_case(spec.cycles[0], "file")
    cr = ev.evaluate_case(
        case, ["predictive", "aecms"], [60.0], 2, pt, predictor=CyclePredictor(body=pt.params.body)
    )
    ref = [ev.run_row(cr, run) for run in cr.runs]
    assert len(ref) == len(rows)
    for want, got in zip(ref, rows, strict=True):
        for k, v in want.items():
            if k in sweep.TIMING_COLUMNS:
                continue
            if isinstance(v, float) and math.isnan(v):
                assert got[k] == "nan", k
            else:
                assert got[k] == str(v), (k, got[k], v)


def test_failed_cells_are_recorded_and_do_not_stop_the_sweep(
    runs: dict[int, tuple[sweep.SweepRun, Path]],
) -> None:
    _, d = runs[1]
    rows = _read(d / "sweep.csv")
    broken = [r for r in rows if r["cycle"] == "broken"]
    assert [r["strategy"] for r in broken] == ["ecms-opt", "dp", "predictive", "aecms"] * 2
    for r in broken:
        assert r["status"] == "failed"
        assert "broken.csv: line 3, column 2 (speed_kmh)" in r["error"]
        assert r["terminal_soc_pct"] == ""
    tiny = [r for r in rows if r["cycle"] == "trip" and r["vehicle"] != "base"]
    assert [r["strategy"] for r in tiny] == ["ecms-opt", "dp", "predictive", "aecms"]
    assert tiny[0]["vehicle.battery.capacity_ah"] == str(TINY)
    for r in tiny:
        dp = r["strategy"] == "dp"
        want = "no admissible trajectory" if dp else "soc: must lie in [0, 1]"
        assert r["status"] == "failed" and want in r["error"], r["error"]
        tb = (d / r["traceback_file"]).read_text(encoding="utf-8")
        kind = "NoAdmissibleTrajectory: " if dp else "ValueError: "
        assert tb.startswith("Traceback") and kind in tb and want in tb
    base = [r for r in rows if r["cycle"] == "trip" and r["vehicle"] == "base"]
    assert base[0]["vehicle.battery.capacity_ah"] == "6.0"
    summary = _read(d / "summary.csv")
    assert {(s["cycle"], s["vehicle"], s["strategy"], s["failed"]) for s in summary} >= {
        ("trip", "base", "predictive H=60", "0"),
        ("broken", "base", "predictive H=60", "1"),
    }
    for fig in ("fuel_gap.png", "terminal_soc.png", "beta_hat_error.png"):
        assert (d / fig).stat().st_size > 1000


def test_resume_skips_finished_cells(
    spec: sweep.SweepSpec,
    runs: dict[int, tuple[sweep.SweepRun, Path]],
    two_workers: Any,
    tmp_path: Path,
) -> None:
    first, d1 = runs[1]
    d = tmp_path / "resumed"
    shutil.copytree(d1, d)
    store = d / "cells.jsonl"
    lines = store.read_text(encoding="utf-8").splitlines(keepends=True)
    rows = _read(d1 / "sweep.csv")
    drop = {
        r["key"]
        for r in rows
        if (r["cycle"], r["vehicle"], r["strategy"]) == ("trip", "base", "predictive")
    }
    assert len(drop) == 2
    kept = [ln for ln in lines if not any(k in ln for k in drop)]
    store.write_text("".join(kept) + '{"key": "torn', encoding="utf-8")  # and a torn line
    plan = sweep.make_plan(spec, load_case)
    again = sweep.run_sweep(plan, d, client=two_workers, progress=False)
    sweep.write_outputs(again, d)
    n_failed_on_worker = 4  # the tiny battery's cells: failed cells are retried
    assert again.ran == 2 + n_failed_on_worker
    assert again.skipped == first.ran - n_failed_on_worker - 2
    assert again.notes and "1 unreadable line(s)" in again.notes[0]
    assert _deterministic(_read(d / "sweep.csv")) == _deterministic(rows)
    # and once more: nothing left but the failures, no cluster needed for ok cells
    third = sweep.run_sweep(sweep.make_plan(spec, load_case), d, client=two_workers, progress=False)
    assert third.ran == n_failed_on_worker and third.skipped == first.ran - n_failed_on_worker


def test_the_command_on_a_running_scheduler(
    spec: sweep.SweepSpec,
    runs: dict[int, tuple[sweep.SweepRun, Path]],
    two_workers: Any,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """``hev-ecms sweep --scheduler ADDRESS``: the cells run on that scheduler's workers and
    give the rows of the local-cluster sweep; a re-run of the command skips them."""
    from hev_ecms_ros.cli import main

    trip = Path(spec.cycles[0].value)
    (tmp_path / "trip.csv").write_text(trip.read_text(encoding="utf-8"), encoding="utf-8")
    path = tmp_path / "s.yaml"
    path.write_text(
        "cycles: [trip.csv]\nstrategies: [aecms]\nhorizons: [60]\nseeds: 2\n", encoding="utf-8"
    )
    out = tmp_path / "out"
    address = two_workers.scheduler.address
    args = ["sweep", "--spec", str(path), "--out", str(out), "--scheduler", address]
    assert main([*args, "--no-progress"]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert {"cells: 3", "ran: 3", "skipped: 0", "failed: 0"} <= set(printed)
    got = _deterministic(_read(out / "sweep.csv"))
    want = [
        r
        for r in _deterministic(_read(runs[1][1] / "sweep.csv"))
        if r["cycle"] == "trip" and r["vehicle"] == "base" and r["strategy"] != "predictive"
    ]
    # same cells (the key hashes the file's content, not its path); this spec has no vehicle
    # axis and reads the file from another directory
    drop = ("source", "vehicle.battery.capacity_ah")
    assert [{k: v for k, v in r.items() if k not in drop} for r in got] == [
        {k: v for k, v in r.items() if k not in drop} for r in want
    ]
    assert main([*args, "--no-progress"]) == 0
    assert {"ran: 0", "skipped: 3"} <= set(capsys.readouterr().out.splitlines())


def test_a_route_gives_the_rows_of_evaluate_with_that_route(
    two_workers: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A spec's ``route``: JN1015 (flat) with ``lookahead`` over the pass of config/routes/
    (another road: a route_check warning) gives ``evaluate --route`` 's rows, every column but
    the compute time, and its ``route_check:`` line (naming the file as each was given it)."""
    from hev_ecms_ros.cli import main
    from hev_ecms_ros.core.config import config_dir

    route = tmp_path / "pass.csv"
    shutil.copyfile(config_dir() / "routes" / "pass_santa_cruz_mountains.csv", route)
    spec = tmp_path / "s.yaml"
    spec.write_text(
        "cycles: [jn1015]\nstrategies: [lookahead]\nseeds: 1\nroute: pass.csv\n", encoding="utf-8"
    )
    args = ["sweep", "--spec", str(spec), "--out", str(tmp_path / "sweep")]
    assert main([*args, "--scheduler", two_workers.scheduler.address, "--no-progress"]) == 0
    swept = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("route_check:")]
    ev_args = ["evaluate", "--standard", "jn1015", "--strategy", "lookahead", "--seeds", "1"]
    assert main([*ev_args, "--route", str(route), "--out", str(tmp_path / "ev")]) == 0
    said = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("route_check:")]
    assert len(said) == 1 and "may not be the road driven (the road of jn1015)" in said[0]
    assert swept == [said[0].replace(str(route), str(route.resolve()))]
    want = _read(tmp_path / "ev" / "evaluate.csv")
    got = _read(tmp_path / "sweep" / "sweep.csv")
    assert (
        [r["strategy"] for r in got]
        == [r["strategy"] for r in want]
        == [
            "ecms-opt",
            "dp",
            "lookahead",
        ]
    )
    for w, g in zip(want, got, strict=True):
        assert {k: v for k, v in w.items() if k != "compute_time_s"} == {
            k: g[k] for k in w if k != "compute_time_s"
        }
