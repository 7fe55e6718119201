"""Compression study (section 2.2): bookkeeping, determinism, the paper's trends, the command."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from hev_ecms_ros.cli import main as cli_main
from hev_ecms_ros.core.powertrain.vehicle import BodyParams
from hev_ecms_ros.core.predictor import load_predictor_params
from hev_ecms_ros.core.scenario import database_cycle
from hev_ecms_ros.core.studies import (
    StudyParams,
    compression_study,
    load_study_params,
    parse_study_params,
)

BODY = BodyParams(1590.0, 0.013, 0.32, 2.2, 1.2, 9.81, 0.3)  # paper Table 1
SMALL = StudyParams(lengths_s=(180, 900, 1440, 1800, 2700), generations=40, seed=7)


@pytest.fixture(scope="module")
def result():  # type: ignore[no-untyped-def]
    return compression_study(database_cycle(), BODY, load_predictor_params(), SMALL)


def test_bookkeeping(result) -> None:  # type: ignore[no-untyped-def]
    assert result.modes == ("precise", "integrated")
    assert len(result.summaries) == 2 * 5
    assert len(result.rows()) == 2 * 5 * 40
    db = result.database
    for (mode, length), rel in result.relative.items():
        assert rel.shape == (40, 4)
        # max-speed column is consistent with the stored max speeds (m/s)
        np.testing.assert_allclose(
            rel[:, 2], result.max_speed[(mode, length)] / db.speed.max() - 1, rtol=1e-12
        )
    for (mode, length), v in result.typical.items():
        assert v.size == length
        # the typical trace's std difference, recomputed here, is one of the generations'
        assert (
            np.min(np.abs(result.relative[(mode, length)][:, 3] - (v.std() / db.speed.std() - 1)))
            < 1e-12
        )
    assert set(result.example) == {"precise", "integrated"}
    assert result.example["precise"]["speed"].size == 1800


def test_same_seed_same_study(result) -> None:  # type: ignore[no-untyped-def]
    again = compression_study(
        database_cycle(), BODY, load_predictor_params(), SMALL, modes=["precise"]
    )
    np.testing.assert_array_equal(
        again.relative[("precise", 900)], result.relative[("precise", 900)]
    )


def test_paper_trends(result) -> None:  # type: ignore[no-untyped-def]
    """Section 2.2: short generations miss the high-speed part; long ones settle near 0."""
    for mode in result.modes:
        short, long = result.summary(mode, 180), result.summary(mode, 2700)
        assert abs(short.median["std_speed"]) > 0.3
        assert abs(long.median["std_speed"]) < 0.15
        assert short.reach_100kmh_share < long.reach_100kmh_share
        assert long.within_10pct["max_speed"] > short.within_10pct["max_speed"]


def test_study_params_validation() -> None:
    assert load_study_params().lengths_s == (180, 360, 540, 720, 900, 1080, 1260, 1440, 1620,
                                             1800, 2700)  # fmt: skip
    assert load_study_params().generations == 200
    with pytest.raises(ValueError, match=r"study\.lengths_s"):
        parse_study_params({"lengths_s": [], "generations": 5, "seed": 0})
    with pytest.raises(ValueError, match=r"study\.generations"):
        parse_study_params({"lengths_s": [10], "generations": 0, "seed": 0})
    with pytest.raises(ValueError, match="unknown"):
        parse_study_params({"lengths_s": [10], "generations": 1, "seed": 0, "x": 1})
    with pytest.raises(ValueError, match="mode"):
        compression_study(database_cycle(), BODY, load_predictor_params(), SMALL, modes=["exact"])


@pytest.mark.slow
def test_command_writes_csv_figures_and_table(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "study"
    code = cli_main(
        ["study", "compression", "--generations", "5", "--out", str(out), "--modes", "precise"]
    )
    assert code == 0
    captured = capsys.readouterr()
    assert "precise" in captured.out and "L s" in captured.out
    assert "11/11" in captured.err  # progress bar on stderr
    with (out / "compression_generations.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 11 * 5
    assert {"rel_std_speed", "rel_max_speed", "valid"} <= set(rows[0])
    for name in ("fig5_std_speed.png", "fig6_max_speed.png", "fig7_typical.png"):
        assert (out / name).stat().st_size > 1000
    assert cli_main(["study", "compression", "--generations", "0", "--out", str(out)]) == 2
