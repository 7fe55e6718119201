"""The soak report's reading of the β updates (benchmarks/bench_soak.py, ``update_lines``) and
the outcome of each update note (``core.ems.beta.update_outcome``): the notes come from the
core's own solves on horizons whose outcome is known by hand (test/core/ems/test_beta_window.py
has the same shapes: 900 s climbing 4.13 % at 87 km/h is several times the window's energy,
and with the kick-down counting on engine + motor, sixth is kept and the motor must assist;
standing still on a 4.3° slope the SoC falls at any β, far from the window), the look-ahead
plan's notes written out as ``OnboardEms.plan`` writes them."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from benchmarks.bench_soak import tally_updates, update_lines
from hev_ecms_ros.core.cycles import DriveCycle
from hev_ecms_ros.core.ems.beta import (
    INVALID_NO_FIT_KEPT,
    SOLVED,
    UNRECOGNISED,
    WINDOW_BINDS_KEPT,
    beta_from_demands,
    beta_from_prediction,
    update_outcome,
)
from hev_ecms_ros.core.powertrain import Powertrain, load_vehicle_params
from test.core.powertrain.models import with_kick_down_counting_motor

H = 900


@pytest.fixture(scope="module")
def notes() -> dict[str, str]:
    pt = Powertrain(load_vehicle_params())
    with_motor = with_kick_down_counting_motor(pt)

    def steady(speed_kmh: float, slope_rad: float, n: int = H, on: Powertrain = pt) -> object:
        return on.demand(np.full(n, speed_kmh / 3.6), np.zeros(n), np.full(n, slope_rad))

    climb = steady(87.0, math.atan(0.0413), on=with_motor)
    parked = steady(0.0, math.radians(4.3))
    gentle = steady(50.0, math.atan(0.01))
    out = {
        "binds": beta_from_demands(with_motor, [climb], 1.0, 0.66, 0.70, 0.0, 2.9).reason,
        "invalid": beta_from_demands(pt, [parked], 1.0, 0.66, 0.70, 0.0, 2.9, valid=False).reason,
        "limit": beta_from_demands(pt, [parked], 1.0, 0.66, 0.70, 0.0, 2.9).reason,
        "inexact": beta_from_demands(pt, [gentle], 1.0, 0.66, 0.70, 0.0, 2.9).reason,
        "clipped": beta_from_demands(pt, [gentle], 1.0, 0.66, 0.70, 500.0, 2.9).reason,
    }
    cyc = DriveCycle("c", np.arange(5.0), np.zeros(5))
    kept = beta_from_prediction(pt, cyc, 0.66, 0.7, 0.0, 2.9, valid=False, invalid_policy="keep")
    out["policy"] = kept.reason
    return out


def test_each_core_note_has_its_outcome(notes: dict[str, str]) -> None:
    assert update_outcome(notes["binds"]) == WINDOW_BINDS_KEPT
    assert update_outcome(notes["invalid"]) == INVALID_NO_FIT_KEPT
    assert update_outcome(notes["limit"]) == "no bracket: the limit that came closest"
    # a constant demand: every sample flips at one β, the bracket closes on the step
    step = "solve inexact: the bracket closed on a step"
    assert update_outcome(notes["inexact"]) == step
    # eq. 25's clip (γ = 500 over 4 pp) follows the solve's outcome: none of its own
    assert "clipped" in notes["clipped"] and update_outcome(notes["clipped"]) == step
    assert update_outcome("eq. 25 gave 22.7605: clipped to [1, 6]") == SOLVED
    assert update_outcome(notes["policy"]) == "invalid prediction: previous beta kept"
    assert update_outcome("ok") == SOLVED
    plan = "look-ahead plan on the predicted speed: SoC 63.00 -> target 30.00 % (planned 30.01 %)"
    assert update_outcome(plan) == "look-ahead plan"
    flagged = f"{plan} (the prediction was flagged invalid; planned on it all the same)"
    assert update_outcome(flagged) == "look-ahead plan on a prediction flagged invalid"
    costate = f"{flagged}; no finite costate: previous beta_hat kept"
    assert update_outcome(costate) == "look-ahead plan: no finite costate, previous beta_hat kept"
    assert update_outcome("a note nobody writes") == UNRECOGNISED


def test_the_report_explains_window_binds_and_invalid_predictions(notes: dict[str, str]) -> None:
    """A hand-made series of the ecms node's update reports: 7 updates, no bracket at 3 of
    them (2: the window binds, 4: an invalid prediction, 6: a valid one at the limit), so 1 is
    unexplained; one note no outcome reads."""
    series = [
        ("0", "ok"),
        ("1", notes["inexact"]),
        ("2", notes["binds"]),
        ("3", notes["clipped"]),
        ("4", notes["invalid"]),
        ("5", "a note nobody writes"),
        ("6", notes["limit"]),
    ]
    ups = [{"update_index": j, "update_note": n} for j, n in series]
    t = tally_updates(ups)
    assert t.total == 7
    assert t.no_bracket == ["2", "4", "6"]
    assert t.clipped == ["3"]
    assert t.of(SOLVED) == ["0"]
    assert t.of("solve inexact: the bracket closed on a step") == ["1", "3"]
    assert t.of(WINDOW_BINDS_KEPT) == ["2"] and t.of(INVALID_NO_FIT_KEPT) == ["4"]
    assert t.of(UNRECOGNISED) == ["5"]
    lines = update_lines(ups)
    assert lines[0].startswith("beta updates: 7 (solved 1, solve inexact: the bracket closed on")
    assert (
        "no bracket inside the limits at 3 (updates 2, 4, 6), of them 1 where the SoC window "
        "binds and 1 on a prediction flagged invalid (previous beta_hat kept), 1 unexplained "
        "(6); eq. 25 clipped at 1; notes no outcome reads: 1 (5)"
    ) == lines[1]


@pytest.mark.parametrize("hours", ["0.05", "0", "-1"])
def test_a_drive_too_short_or_empty_is_refused_in_one_line(
    hours: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """0.05 h of driving (898 m) holds no hill of the closed road's band: a one-line refusal
    naming the option, not a traceback, and nothing written."""
    from benchmarks import bench_soak

    with pytest.raises(SystemExit) as exc:
        bench_soak.main(["--hours", hours, "--out", str(tmp_path / "out")])
    text = str(exc.value.code) if exc.value.code not in (None, 2) else capsys.readouterr().err
    assert "--hours" in text, text
    assert "Traceback" not in text
    assert not (tmp_path / "out").exists()
