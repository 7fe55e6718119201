"""DP's SoC grid (config/ecms.yaml ``dp.soc_step``) against its own convergence criterion, on the
real drive where the earlier 0.1 % grid failed it: halving the step must change DP's fuel by
< 0.1 %, and DP re-solved for β_opt's terminal SoC must not burn more than ECMS with β_opt.

The drive is GENIVI's Chablais NMEA log (test/data/drives/README.md: source and licence), read
the way ``hev-ecms import`` + ``--cycle`` read it. Over its long standstills the SoC drifts by
less than a grid step per sample; on a 0.1 % grid the interpolated cost-to-go diffused and DP
came out 0.82 % above its own converged value and 0.66 % above β_opt; with the feasible floor
per stage (ems.dp) the 0.1 % grid passes both tests too."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from hev_ecms_ros.commands.cycle_input import read_cycle_file
from hev_ecms_ros.core import report
from hev_ecms_ros.core.cycles import write_cycle_csv
from hev_ecms_ros.core.ems import load_ecms_params, solve_dp
from hev_ecms_ros.core.powertrain import Powertrain, load_vehicle_params
from hev_ecms_ros.core.scenario.run import run_scenario
from hev_ecms_ros.gnsslog import ImportRules, build_drive, read_log

DRIVE = Path(__file__).resolve().parents[2] / "data" / "drives" / "genivi_z205_chablais.nmea"


@pytest.fixture(scope="module")
def chablais(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    drive = build_drive(read_log(DRIVE), ImportRules.from_config())
    t, v, h = drive.cycle_columns()
    path = write_cycle_csv(tmp_path_factory.mktemp("chablais") / "chablais.csv", t, v, h, ())
    cycle = read_cycle_file(path).cycle
    pt = Powertrain(load_vehicle_params())
    demand = pt.demand(cycle.speed, cycle.accel, cycle.slope)
    return cycle, pt, demand


# the reference grid, and the 0.1 % grid that failed both tests while the lowest finite node of
# the cost-to-go climbed one step per standstill sample (before DP carried its feasible floor)
STEPS = (None, 0.001)


@pytest.mark.parametrize("step", STEPS)
def test_halving_the_dp_grid_changes_its_fuel_by_less_than_a_tenth_of_a_percent(
    chablais, step
) -> None:  # type: ignore[no-untyped-def]
    cycle, pt, demand = chablais
    dpp = load_ecms_params().dp
    dpp = dpp if step is None else replace(dpp, soc_step=step)
    coarse = solve_dp(pt, demand, 0.70, dpp, dt=cycle.dt)
    fine = solve_dp(pt, demand, 0.70, replace(dpp, soc_step=dpp.soc_step / 2), dt=cycle.dt)
    # same terminal SoC within a grid step, priced at the β_opt exchange rate below
    assert abs(coarse.terminal_soc - fine.terminal_soc) <= dpp.soc_step
    rel = (coarse.fuel_energy - fine.fuel_energy) / fine.fuel_energy
    assert abs(rel) < 1e-3, rel


@pytest.mark.parametrize("grid_step", STEPS)
def test_dp_is_not_beaten_by_beta_opt_on_the_real_drive(chablais, grid_step) -> None:  # type: ignore[no-untyped-def]
    """As the scenarios' test: DP re-solved for β_opt's end SoC (rounded to the grid), the rest
    priced at β_opt; slack = the fuel value of half a grid step of SoC (interpolation)."""
    cycle, pt, demand = chablais
    p = load_ecms_params()
    opt = run_scenario(cycle, pt, "ecms-opt", soc_initial=0.70, params=p)
    kg_per_soc = report.fuel_kg_per_soc(pt, 0.70, opt.beta_log[0].beta)
    dpp = p.dp if grid_step is None else replace(p.dp, soc_step=grid_step)
    step = dpp.soc_step
    dp = solve_dp(pt, demand, 0.70, dpp, target_soc=round(opt.terminal_soc / step) * step)
    lhv = pt.params.engine.lower_heating_value
    dp_kg = dp.fuel_energy / lhv + kg_per_soc * (opt.terminal_soc - dp.terminal_soc)
    assert dp_kg <= opt.fuel_kg + kg_per_soc * step / 2, (dp_kg, opt.fuel_kg)
