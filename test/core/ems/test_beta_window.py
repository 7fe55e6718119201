"""β̂ when the battery window binds: a predicted horizon that climbs or descends farther than
the pack can supply or take keeps the previous β̂ (core.ems.beta, "window binds").

References: the potential energy m·g·Δh of the horizon against the pack's usable energy
Q·V_oc·(soc_max − soc_min) from config/vehicle.yaml (hand calculation), and the SoC window of
the same file. The cycles are the shape of the Markov predictions that left the bracket on the
long drives of docs/design_decisions.md: 900 s at a constant speed on a constant grade.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hev_ecms_ros.core.ems import load_ecms_params, simulate_fixed_beta, solve_beta
from hev_ecms_ros.core.ems.beta import beta_from_demands, window_binds
from hev_ecms_ros.core.powertrain import Powertrain, battery, load_vehicle_params
from test.core.powertrain.models import with_kick_down_counting_motor

G = 9.81
H = 900  # samples of 1 s


@pytest.fixture(scope="module")
def pt() -> Powertrain:
    return Powertrain(load_vehicle_params())


def _steady(pt: Powertrain, speed_kmh: float, grade: float) -> object:
    n = H
    return pt.demand(np.full(n, speed_kmh / 3.6), np.zeros(n), np.full(n, math.atan(grade)))


def _window_energy_j(pt: Powertrain) -> float:
    b = pt.params.battery
    mid = 0.5 * (b.soc_min + b.soc_max)
    voc = float(battery.open_circuit_voltage(b, mid))
    return b.capacity_ah * 3600.0 * voc * (b.soc_max - b.soc_min)


@pytest.mark.parametrize(
    ("speed_kmh", "grade", "bound", "counts_motor"),
    [
        (87.0, 0.0413, "soc_min", True),
        (70.0, -0.0436, "soc_max", False),
        (106.0, -0.049, "soc_max", False),
    ],
    ids=["climb", "descent", "fast-descent"],
)
def test_a_horizon_beyond_the_window_keeps_the_previous_beta_hat(
    pt: Powertrain, speed_kmh: float, grade: float, bound: str, counts_motor: bool
) -> None:
    """The climb binds at soc_min at any beta only where the motor must assist: with the
    kick-down counting on engine + motor (``kick_down_counts_motor: true``) sixth is kept at
    87 km/h on 4.13 %, beyond the engine's full load alone; the default kick-down takes a gear
    in which the engine alone carries the climb, and a high beta then holds the SoC."""
    lo, hi = load_ecms_params().ecms.beta_limits
    if counts_motor:
        alone = _steady(pt, speed_kmh, grade)  # the default: the engine alone carries it
        steered = [simulate_fixed_beta(pt, alone, 0.66, beta).terminal_soc for beta in (lo, hi)]
        assert steered[1] - steered[0] > 0.3, steered
        pt = with_kick_down_counting_motor(pt)
    b = pt.params.battery
    rise_m = speed_kmh / 3.6 * H * math.sin(math.atan(grade))
    # the horizon's potential energy is several times what the window holds (hand calculation)
    assert abs(pt.params.body.mass * G * rise_m) > 3.0 * _window_energy_j(pt)
    d = _steady(pt, speed_kmh, grade)
    soc0, prev = 0.66, 2.9
    # every β of the limits ends the horizon at the same window bound: β does not steer it
    ends = [simulate_fixed_beta(pt, d, soc0, beta).terminal_soc for beta in (lo, 3.0, hi)]
    edge = getattr(b, bound)
    assert all(abs(e - edge) < 0.005 for e in ends), ends
    sol = solve_beta(pt, d, soc0)
    assert not sol.bracketed and window_binds(sol, (b.soc_min, b.soc_max))
    up = beta_from_demands(pt, [d], 1.0, soc0, 0.70, 0.0, prev)
    assert up.beta_hat == prev and up.beta == prev
    assert not up.used_prediction and not up.solved
    assert "no bracket" in up.reason and "the SoC window binds at any beta" in up.reason


def test_a_horizon_the_window_can_hold_is_solved_as_before(pt: Powertrain) -> None:
    """A gentler climb (1 %, 50 km/h: within the window's energy) brackets a β̂ of its own."""
    d = _steady(pt, 50.0, 0.01)
    rise_m = 50.0 / 3.6 * H * math.sin(math.atan(0.01))
    assert pt.params.body.mass * G * rise_m < _window_energy_j(pt)
    sol = solve_beta(pt, d, 0.66)
    assert sol.bracketed
    up = beta_from_demands(pt, [d], 1.0, 0.66, 0.70, 0.0, 2.9)
    assert up.used_prediction and up.beta_hat == sol.beta


def test_no_bracket_away_from_the_window_still_takes_the_limit(pt: Powertrain) -> None:
    """Standing still the SoC falls a little at any β: no bracket, but it stays
    far inside the window, so the limit that came closest is β̂ (it pulls toward the target)."""
    n = 5
    d = pt.demand(np.zeros(n), np.zeros(n), np.zeros(n))
    sol = solve_beta(pt, d, 0.66)
    b = pt.params.battery
    assert not sol.bracketed and not window_binds(sol, (b.soc_min, b.soc_max))
    up = beta_from_demands(pt, [d], 1.0, 0.66, 0.70, 0.0, 2.9)
    assert up.used_prediction and up.beta_hat == sol.beta == load_ecms_params().ecms.beta_limits[1]


def test_no_bracket_on_an_invalid_prediction_keeps_the_previous_beta_hat(pt: Powertrain) -> None:
    """The same no-bracket horizon as above, but from a prediction the predictor rejected (the
    shape that ended a real 0.5 Hz drive at +14.8 pp: a chain held 900 s in a standstill state
    on a 4.3° slope): β = 6 there is no estimate, so the previous β̂ stays; a valid one of the
    same shape still takes the limit (the test above)."""
    d = pt.demand(np.zeros(H), np.zeros(H), np.full(H, math.radians(4.3)))
    sol = solve_beta(pt, d, 0.66)
    b = pt.params.battery
    assert not sol.bracketed and not window_binds(sol, (b.soc_min, b.soc_max))
    up = beta_from_demands(pt, [d], 1.0, 0.66, 0.70, 0.0, 2.9, valid=False)
    assert up.beta_hat == 2.9 and up.beta == 2.9 and not up.used_prediction
    assert "previous beta_hat 2.9000 kept" in up.reason
    trusted = beta_from_demands(pt, [d], 1.0, 0.66, 0.70, 0.0, 2.9)
    assert trusted.used_prediction and trusted.beta_hat == sol.beta


def test_an_invalid_prediction_that_brackets_is_used(pt: Powertrain) -> None:
    """Invalid but solvable: β̂ is its solve's (invalid_prediction: use)."""
    d = _steady(pt, 50.0, 0.01)
    sol = solve_beta(pt, d, 0.66)
    assert sol.bracketed
    up = beta_from_demands(pt, [d], 1.0, 0.66, 0.70, 0.0, 2.9, valid=False)
    assert up.used_prediction and up.beta_hat == sol.beta
