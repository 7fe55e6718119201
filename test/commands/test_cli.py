"""The `hev-ecms` command line: the cycle table, clear errors on bad input, the simulate
summary of every strategy."""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import pytest

from hev_ecms_ros.cli import main


def test_cycles_table_matches_published_figures(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["cycles"]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0]: line for line in out.splitlines() if line.strip()}
    # Published figures (UNECE GTR 15, UNECE R83, MLIT 10-15 mode): WLTC3b 1800 s, 23.27 km,
    # mean 46.5 km/h, max 131.3 km/h; NEDC 1180 s, 11.01 km, 33.6 / 120 km/h; JN1015 660 s,
    # 4.16 km, 22.7 / 70 km/h.
    for name, duration, km, mean, vmax in (
        ("wltc3b", 1800, 23.27, 46.5, 131.3),
        ("nedc", 1180, 11.01, 33.6, 120.0),
        ("jn1015", 660, 4.16, 22.7, 70.0),
    ):
        nums = [float(x) for x in re.findall(r"\d+\.?\d*", rows[name][len(name) :])]
        # ours (published) pairs: duration, distance, mean, max
        assert nums[0] == duration and nums[1] == duration
        assert abs(nums[2] - km) <= 0.02 and nums[3] == pytest.approx(km, abs=1e-3)
        assert round(nums[4], 1) == mean and round(nums[6], 1) == vmax


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["bag-info", "/nonexistent/bag"], "bag not found"),
        (
            ["simulate", "--scenario", "1", "--strategy", "predictive", "--horizon", "-5"],
            "horizon_s",
        ),
    ],
)
def test_bad_input_gives_a_clear_error(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "error" in err and message in err


@pytest.mark.parametrize(
    "argv",
    [
        ["make-bags", "--only", "jn1015", "--out"],
        ["evaluate", "--standard", "jn1015", "--strategy", "aecms", "--out"],
        ["study", "compression", "--generations", "1", "--out"],
    ],
)
def test_an_output_directory_that_is_a_file_is_one_error_line(
    argv: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # it was a FileExistsError traceback from mkdir
    path = tmp_path / "notes.txt"
    path.write_text("mine\n", encoding="utf-8")
    assert main([*argv, str(path)]) == 2
    err = capsys.readouterr().err
    # one line, before any work (the study's progress bar ran its whole study first)
    assert err == (
        f"hev-ecms {argv[0]}: error: {path}: a file exists there, not a directory (an output "
        "directory)\n"
    ), err
    assert path.read_text(encoding="utf-8") == "mine\n"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["simulate", "--cycle"],
            "{}: a GPX GNSS log, not a cycle file: `hev-ecms import {} --out DIR` writes its bag "
            "DIR and its cycle file DIR/<name>.csv, either of them a --cycle",
        ),
        (
            ["launch", "--bag"],
            "{}: expected a bag directory or a .mcap file; a GPX GNSS log becomes one with "
            "`hev-ecms import {} --out DIR`",
        ),
        (["bag-info"], "{}: expected a bag directory or a .mcap file; a GPX GNSS log becomes"),
    ],
)
def test_a_gnss_log_given_for_a_cycle_or_a_bag_says_to_import_it(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # it was "unknown column '<?xml version=...'" (simulate) or only the bag rule (launch)
    log = tmp_path / "ride.gpx"
    log.write_text('<?xml version="1.0"?><gpx version="1.1"></gpx>\n', encoding="utf-8")
    assert main([*argv, str(log)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"hev-ecms {argv[0]}: error: " + message.format(log, log)), err


def test_unknown_choice_is_rejected_by_the_parser(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["simulate", "--scenario", "3", "--strategy", "dp"])
    assert exc.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


@pytest.mark.parametrize(
    "strategy",
    [
        "ecms-opt",
        "predictive",
        "predictive-paper",
        "predictive-ensemble",
        "oracle",
        "aecms",
        "aecms-terrain",
        "lookahead",
        "lookahead-oracle",
        "dp",
    ],
)
def test_simulate_prints_the_key_value_lines_for_every_strategy(
    strategy: str, tmp_path: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    from hev_ecms_ros.core import cycles
    from hev_ecms_ros.core.strategies import strategy_names

    assert strategy in strategy_names()
    w = cycles.wltc3b()
    rows = "\n".join(f"{k},{3.6 * float(v)!r}" for k, v in enumerate(w.speed[:301]))
    path = tmp_path / "trip.csv"
    path.write_text("time_s,speed_kmh\n" + rows + "\n", encoding="utf-8")
    argv = ["simulate", "--cycle", str(path), "--strategy", strategy, "--horizon", "150"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    keys = dict(line.split(": ", 1) for line in out.splitlines() if ": " in line[:40])
    for k in ("terminal_soc_pct", "fuel_l_per_100km", "compute_time_s"):
        assert math.isfinite(float(keys[k])), (k, out)
    assert keys["strategy"] == strategy


def test_a_reader_that_stops_reading_ends_the_command_without_a_traceback() -> None:
    """`hev-ecms echo /gnss/fix --bag bags/jn1015 | head -1`: the reader closes the pipe after
    one line; the command then ends (exit 141, as a process killed by SIGPIPE shows in a shell)
    with nothing on stderr, not with a BrokenPipeError traceback."""
    import subprocess
    import sys

    from ..conftest import REPO

    proc = subprocess.Popen(
        [sys.executable, "-m", "hev_ecms_ros.cli", "echo", "/gnss/fix", "--bag", "bags/jn1015"],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert proc.stdout is not None and proc.stderr is not None
    first = proc.stdout.readline()
    proc.stdout.close()  # as `head -1` does after its line
    err = proc.stderr.read().decode()
    code = proc.wait(timeout=60)
    assert first.startswith(b"header:")
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
    assert code == 141, (code, err)


def test_every_help_text_is_plain_text() -> None:
    """`hev-ecms <cmd> -h` is read in a terminal: no reStructuredText markup of a docstring
    (``literal``, :mod:`role`) in any command's help."""
    import argparse

    from hev_ecms_ros.cli import build_parser

    def parsers(p: argparse.ArgumentParser) -> list[argparse.ArgumentParser]:
        found = [p]
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub in action.choices.values():
                    found += parsers(sub)
        return found

    for p in parsers(build_parser()):
        text = p.format_help()
        assert "``" not in text and not re.search(r":\w+:`", text), (p.prog, text)
