"""Report tables: gaps computed from the results, files written."""

from __future__ import annotations

import numpy as np
import pytest

from hev_ecms_ros.core import report
from hev_ecms_ros.core.scenario.run import BetaLogEntry, ScenarioResult


def _result(strategy: str, fuel_kg: float, soc_end: float, horizon=None) -> ScenarioResult:
    n = 11
    t = np.arange(n, dtype=float)
    rate = np.full(n, fuel_kg / n)
    z = np.zeros(n)
    soc = np.linspace(0.7, soc_end, n)
    log = [
        BetaLogEntry(0.0, 0.7, 2.5, 2.5, True, ""),
        BetaLogEntry(5.0, soc[5], 2.4, 2.45, True, ""),
    ]
    return ScenarioResult(
        strategy,
        "c",
        horizon,
        t,
        z + 10,
        soc,
        z + 2.5,
        rate,
        np.cumsum(rate),
        z,
        z,
        z,
        z,
        z,
        z,
        z,
        z,
        z,
        0.7,
        100e3,
        750.0,
        log if strategy == "predictive" else [],
    )


def test_table2_gaps_and_litres(tmp_path):
    rs = [
        _result("ecms-opt", 4.41 * 0.75, 0.7001),
        _result("predictive", 4.50 * 0.75, 0.7007, 900.0),
        _result("dp", 4.30 * 0.75, 0.70),
    ]
    rows = report.table2_rows(rs)
    assert rows[0]["fuel_l_per_100km"] == pytest.approx(4.41, abs=1e-3)  # 100 km driven
    assert rows[1]["gap_to_beta_opt_pct"] == pytest.approx(100 * (4.50 / 4.41 - 1), abs=0.01)
    assert rows[1]["gap_to_dp_pct"] == pytest.approx(100 * (4.50 / 4.30 - 1), abs=0.01)
    md = report.write_table(rows, tmp_path / "t2")
    assert "predictive H=900" in md and (tmp_path / "t2.csv").is_file()
    t3 = report.table3_rows(rs)
    assert [r["time_s"] for r in t3] == [0.0, 5.0, 10.0]
    assert t3[-1]["predictive H=900"] == pytest.approx(70.07, abs=1e-3)


def test_soc_correction_matches_a_hand_calculation():
    from hev_ecms_ros.core.powertrain import Powertrain, load_vehicle_params

    pt = Powertrain(load_vehicle_params())
    # config/vehicle.yaml: Q = 6 Ah, LHV 42.5 MJ/kg; Voc(0.7) of 66 Saft cells
    # (config/data/battery_cell.csv): 66 · (3.616 + 3.752) / 2 V
    hand = 2.5 * 6.0 * 3600.0 * 66 * (3.616 + 3.752) / 2 / 42.5e6
    assert report.fuel_kg_per_soc(pt, 0.7, 2.5) == pytest.approx(hand, rel=1e-9)
    r = _result("predictive", 3.0, 0.71, 900.0)
    assert report.corrected_fuel_kg(r, hand) == pytest.approx(3.0 - 0.01 * hand, rel=1e-12)
    rows = report.table2_rows([_result("ecms-opt", 3.0, 0.70), r], kg_per_soc=hand)
    assert rows[1]["corrected_gap_to_beta_opt_pct"] == pytest.approx(
        100 * ((3.0 - 0.01 * hand) / 3.0 - 1), abs=0.01
    )
