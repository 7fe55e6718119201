"""`hev-ecms evaluate` and `hev-ecms simulate --cycle`: cycle files, errors, the evaluation.

References: hand calculations (resampled samples, distance), the charge-sustaining property of
the oracle β̂ (a fixed-β run with it on the true slice ends at its start SoC), the independent
``csv`` module reading what the command wrote.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from hev_ecms_ros.cli import main
from hev_ecms_ros.core import cycles

# 3 rows, 2 s apart: 0 -> 36 -> 0 km/h. Resampled to 1 s by linear interpolation:
# 0, 18, 36, 18, 0 km/h = 0, 5, 10, 5, 0 m/s: 5 samples, distance sum(v)·dt = 20 m.
THREE_ROWS = "time_s,speed_kmh\n0,0\n2,36\n4,0\n"


def _write(tmp_path: Path, text: str, name: str = "trip.csv") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def _read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(fh))


def test_csv_reader_resamples_by_linear_interpolation(tmp_path: Path) -> None:
    c = cycles.read_cycle_csv(_write(tmp_path, THREE_ROWS))
    assert c.n_samples == 5 and c.dt == 1.0
    np.testing.assert_allclose(c.speed * 3.6, [0, 18, 36, 18, 0], rtol=0, atol=1e-12)
    assert c.distance == pytest.approx(20.0, abs=1e-12)
    assert np.all(c.slope == 0.0)  # no altitude column: flat
    # non-uniform rows, comments, any column order, an altitude column; by hand at t = 0..4 s
    # (4.5 s of rows: floor(4.5) + 1 = 5 samples): speed 0, 9 (halfway 0 -> 18 km/h), 18,
    # 13.5 and 4.5 (1/4 and 3/4 of the way 18 -> 0 km/h over 2.5 -> 4.5 s) km/h;
    # altitude 10, 10.5, 11, 11, 11 m
    text = "# a comment\naltitude_m,time_s,speed_kmh\n10,0,0\n\n11,2,18\n11,2.5,18\n11,4.5,0\n"
    c = cycles.read_cycle_csv(_write(tmp_path, text))
    np.testing.assert_allclose(c.speed * 3.6, [0, 9, 18, 13.5, 4.5], atol=1e-12)
    np.testing.assert_allclose(c.altitude, [10, 10.5, 11, 11, 11], atol=1e-12)
    # slope from altitude over travelled distance (core/cycles/grade.py): 12.5 m travelled, less
    # than one grade window (config/gnss.yaml grade_window_m): held at 0 throughout
    assert np.all(c.slope == 0.0)


BAD = [
    ("time_s,speed_kmh\n0,0\n1,abc\n2,3\n", 3, 2, "not a number: 'abc'"),
    ("time_s,speed_kmh\n0,0\n1,nan\n2,3\n", 3, 2, "must be finite, got 'nan'"),
    ("time_s,speed_kmh\n0,0\ninf,1\n", 3, 1, "must be finite, got 'inf'"),
    ("time_s,speed_kmh\n0,0\n1,-5\n2,3\n", 3, 2, "negative speed"),
    ("time_s,speed_kmh\n0,0\n2,10\n2,3\n", 4, 1, "does not increase"),
    ("time_s,speed_kmh\n0,0\n2,10\n1,3\n", 4, 1, "does not increase"),
    ("time_s,speed_kmh,altitude_m\n0,0,1\n2,10\n", 3, 3, "missing value"),
    ("time_s,speed_kmh\n0,0,7\n1,1\n", 2, 3, "extra value"),
    ("time_s,speed_mph\n0,0\n1,1\n", 1, 2, "unknown column 'speed_mph'"),
    ("time_s,speed_kmh,time_s\n0,0,0\n", 1, 3, "appears twice"),
    ("time_s,speed_kmh\n0,0\n", 2, 1, "1 data row"),
    ("# only a header\ntime_s,speed_kmh\n", 2, 1, "0 data row"),
    ("time_s,speed_kmh\n0,0\n0.5,3\n", 3, 1, "fewer than 2 samples after resampling"),
]


@pytest.mark.parametrize(("text", "line", "column", "what"), BAD)
def test_bad_cycle_files_name_line_and_column(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    text: str,
    line: int,
    column: int,
    what: str,
) -> None:
    path = _write(tmp_path, text)
    assert main(["simulate", "--cycle", str(path), "--strategy", "aecms"]) == 2
    err = capsys.readouterr().err
    assert f"line {line}, column {column}" in err and what in err, err
    assert "Traceback" not in err


def test_bad_cycle_files_without_a_value_column(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cases = [
        ("speed_kmh\n0\n1\n", "line 1: the header lacks column 'time_s'"),
        ("", "no header line"),
    ]
    for text, what in cases:
        path = _write(tmp_path, text)
        assert main(["evaluate", "--cycle", str(path), "--out", str(tmp_path / "o")]) == 2
        assert what in capsys.readouterr().err
    (tmp_path / "bin.csv").write_bytes(b"\xff\xfe\x00bad")
    assert main(["simulate", "--cycle", str(tmp_path / "bin.csv")]) == 2
    assert "not a UTF-8 text file" in capsys.readouterr().err
    assert main(["simulate", "--cycle", str(tmp_path / "missing.csv")]) == 2
    assert "cycle file not found" in capsys.readouterr().err
    standing = _write(tmp_path, "time_s,speed_kmh\n0,0\n5,0\n")
    assert main(["simulate", "--cycle", str(standing)]) == 2
    assert "travels 0 m" in capsys.readouterr().err


def _keys(out: str) -> dict[str, str]:
    return dict(line.split(": ", 1) for line in out.splitlines() if ": " in line[:40])


def test_simulate_cycle_file_keeps_the_key_value_output(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A 600 s cycle with H = 900: the one update at t = 0 predicts from the prior alone (the
    tail of the database cycle fills the whole 1800 s window) and gets a β̂."""
    w = cycles.wltc3b()
    kmh = [repr(float(3.6 * v)) for v in w.speed[:601]]
    rows = "\n".join(f"{k},{v}" for k, v in enumerate(kmh))
    path = _write(tmp_path, "time_s,speed_kmh\n" + rows + "\n")
    assert main(["simulate", "--cycle", str(path), "--horizon", "900"]) == 0
    out = capsys.readouterr().out
    keys = _keys(out)
    for k in ("terminal_soc_pct", "fuel_l_per_100km", "compute_time_s", "history_prior"):
        assert k in keys, out
    assert keys["samples"] == "601" and keys["road"] == "file"
    assert float(keys["distance_km"]) == pytest.approx(float(np.sum(w.speed[:601])) / 1e3)
    updates = [line for line in out.splitlines() if line.startswith("update t=")]
    assert len(updates) == 1
    assert "[history 1800 s prior + 0 s observed]" in updates[0]
    beta_hat = float(updates[0].split("beta_hat=")[1].split()[0])
    assert math.isfinite(beta_hat)


def test_simulate_says_how_the_history_was_filled_only_where_it_is_read(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The true-future strategies read no history window: no history_prior line and no
    "[history ...]" on their update lines; predictive (the Markov window) has both."""
    w = cycles.wltc3b()
    rows = "\n".join(f"{k},{3.6 * float(v)!r}" for k, v in enumerate(w.speed[:601]))
    path = _write(tmp_path, "time_s,speed_kmh\n" + rows + "\n")
    for strategy, reads in (("oracle", False), ("aecms", False), ("predictive", True)):
        argv = ["simulate", "--cycle", str(path), "--horizon", "300", "--strategy", strategy]
        assert main(argv) == 0
        out = capsys.readouterr().out
        assert ("history_prior" in _keys(out)) is reads, (strategy, out)
        updates = [line for line in out.splitlines() if line.startswith("update t=")]
        assert updates or strategy == "aecms", out
        assert all(("[history " in u) is reads for u in updates), (strategy, updates)


def test_simulate_cycle_from_a_gnss_bag(
    short_bag: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The bag is read as the history node reads it: the run equals the run on the cycle the
    bag was written from, as observed."""
    from hev_ecms_ros.core.powertrain import Powertrain
    from hev_ecms_ros.core.scenario.run import run_scenario

    from ..conftest import short_cycle

    assert main(["simulate", "--cycle", str(short_bag), "--strategy", "ecms-opt"]) == 0
    keys = _keys(capsys.readouterr().out)
    assert keys["samples"] == "60" and keys["source"] == f"bag {short_bag}"
    ref = run_scenario(cycles.observed(short_cycle()), Powertrain(), "ecms-opt")
    assert float(keys["terminal_soc_pct"]) == pytest.approx(100 * ref.terminal_soc, abs=1e-9)
    assert float(keys["fuel_l_per_100km"]) == pytest.approx(ref.fuel_l_per_100km, rel=1e-9)


def test_roads_option_mirrors_the_core() -> None:
    from hev_ecms_ros.commands.options import ROADS
    from hev_ecms_ros.core.scenario import ROADS as CORE_ROADS

    assert ROADS == CORE_ROADS


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("evaluate")
    path = _write(tmp, THREE_ROWS)
    out = tmp / "out"
    argv = ["evaluate", "--cycle", str(path), "--strategy", "predictive", "aecms"]
    assert main([*argv, "--seeds", "2", "--horizon", "900", "--out", str(out)]) == 0
    return path, out


def test_evaluate_three_row_csv(evaluated: tuple[Path, Path]) -> None:
    _path, out = evaluated
    rows = _read_csv(out / "evaluate.csv")
    got = [(r["strategy"], r["horizon_s"], r["seed_index"]) for r in rows]
    # references first, then the stochastic strategy over 2 seeds, the deterministic one once
    assert got == [
        ("ecms-opt", "", ""),
        ("dp", "", ""),
        ("predictive", "900.0", "0"),
        ("predictive", "900.0", "1"),
        ("aecms", "", ""),
    ]
    for r in rows:
        assert r["samples"] == "5" and float(r["distance_km"]) == pytest.approx(0.02)
        assert r["road"] == "file" and r["duration_s"] == "4.0"
    pred = [r for r in rows if r["strategy"] == "predictive"]
    assert [r["stochastic"] for r in pred] == ["True", "True"]
    assert [int(r["predictor_base_seed"]) for r in pred] == [1000, 11000]
    assert rows[-1]["stochastic"] == "False"
    assert float(rows[0]["gap_to_beta_opt_pct"]) == 0.0
    assert float(rows[1]["gap_to_dp_pct"]) == 0.0
    md = (out / "evaluate.md").read_text(encoding="utf-8")
    assert "linear interpolation" in md and "predictive H=900" in md
    assert (out / "fuel_gap.png").stat().st_size > 0 and (out / "soc_trip.png").stat().st_size > 0


def test_evaluate_says_a_horizon_beyond_the_prior_keeps_the_initial_beta(tmp_path: Path) -> None:
    """The prior is the database cycle, WLTC class 3b: 1800 s (UNECE GTR 15); the window is 2H
    (the paper's section 5.1). With H = 1800 s it cannot be filled at t = 0: the update keeps
    the initial β, and the method says so (it said the window is filled from the prior)."""
    out = tmp_path / "out"
    argv = ["evaluate", "--cycle", str(_write(tmp_path, THREE_ROWS)), "--strategy", "predictive"]
    assert main([*argv, "--seeds", "1", "--horizon", "1800", "--out", str(out)]) == 0
    (row,) = [r for r in _read_csv(out / "evaluate.csv") if r["strategy"] == "predictive"]
    assert row["updates"] == "1" and row["beta_hat_updates"] == "0"
    md = " ".join((out / "evaluate.md").read_text(encoding="utf-8").split())
    assert "The database cycle is 1800 s long: with H above 900 s it cannot fill a window " in md
    assert 'keeps its previous β̂ at those updates ("not enough history")' in md, md


def test_evaluate_beta_hat_errors_against_the_charge_sustaining_oracle(
    evaluated: tuple[Path, Path],
) -> None:
    from hev_ecms_ros.core.ems import load_ecms_params, simulate_fixed_beta
    from hev_ecms_ros.core.powertrain import Powertrain

    path, out = evaluated
    ups = _read_csv(out / "evaluate_updates.csv")
    assert len(ups) == 2  # one update (t = 0) per seed
    c = cycles.observed(cycles.read_cycle_csv(path))
    pt = Powertrain()
    d = pt.demand(c.speed, c.accel, c.slope)
    tol = load_ecms_params().ecms.soc_tolerance
    for u in ups:
        assert u["history_prior_s"] == "1800.0" and u["history_observed_s"] == "0.0"
        assert u["oracle_samples"] == "5"  # the true future is what is left of the cycle
        assert u["oracle_full_horizon"] == "False" and u["counted"] == "False"
        oracle = float(u["oracle_beta_hat"])
        err = float(u["beta_hat"]) - oracle
        assert float(u["error"]) == pytest.approx(err, abs=2e-5)
        assert float(u["error_pct"]) == pytest.approx(100 * err / oracle, abs=2e-3)
        if u["oracle_converged"] == "True":
            run = simulate_fixed_beta(pt, d, 0.70, oracle)
            assert abs(run.terminal_soc - 0.70) <= tol


def test_evaluate_is_reproducible(evaluated: tuple[Path, Path], tmp_path: Path) -> None:
    path, out = evaluated
    again = tmp_path / "again"
    argv = ["evaluate", "--cycle", str(path), "--strategy", "predictive", "aecms"]
    assert main([*argv, "--seeds", "2", "--out", str(again)]) == 0

    def strip(rows: list[dict[str, str]]) -> list[dict[str, str]]:
        return [{k: v for k, v in r.items() if k != "compute_time_s"} for r in rows]

    assert strip(_read_csv(again / "evaluate.csv")) == strip(_read_csv(out / "evaluate.csv"))


def test_evaluate_rejects_bad_arguments(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _write(tmp_path, THREE_ROWS)
    for argv, what in (
        (["--strategy", "magic"], "strategy: must be one of"),
        (["--seeds", "0"], "--seeds must be >= 1"),
        (["--horizon", "0.5"], "--horizon"),
    ):
        assert main(["evaluate", "--cycle", str(path), *argv, "--out", str(tmp_path / "o")]) == 2
        assert what in capsys.readouterr().err
    assert main(["evaluate", "--out", str(tmp_path / "o")]) == 2
    assert "at least one --cycle" in capsys.readouterr().err


def test_only_comparable_updates_count_in_the_beta_hat_error() -> None:
    from hev_ecms_ros.core.evaluate import UpdateError

    def u(reason: str, samples: int, unique: bool = True) -> UpdateError:
        return UpdateError(0.0, 0.3, 2.4, 1.0, False, reason, unique, samples, 900, 1800.0, 0.0)

    assert u("", 900).comparable
    assert not u("", 900, unique=False).comparable
    assert u("terminal SoC is a step function of beta: ...", 900).comparable
    assert not u("no bracket: even the lowest beta ...", 900).comparable
    assert not u("", 281).comparable and not u("", 281).full_horizon
    assert u("", 900).error_pct == pytest.approx(140.0)
