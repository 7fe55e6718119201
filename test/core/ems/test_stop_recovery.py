"""The stop recovery E_rec(v) (``feedback.stop_recovery``), the energy a stop from v brings back
into the pack, that the look-ahead plan's end condition leaves room for
(``lookahead.end_kinetic``): against a conservation bound in closed form, against the same stop
stepped in time through the powertrain model, and the reference deceleration against the
standard cycles it is taken from."""

from __future__ import annotations

import numpy as np
import pytest

from hev_ecms_ros.core import cycles
from hev_ecms_ros.core.ems import load_ecms_params
from hev_ecms_ros.core.ems.feedback import stop_energy, stop_recovery, top_speed
from hev_ecms_ros.core.powertrain import Powertrain, battery, load_vehicle_params

PT = Powertrain(load_vehicle_params())
DECEL = load_ecms_params().feedback.stop_decel


def _energy(soc: float = 0.7) -> float:
    b = PT.params.battery
    return float(battery.open_circuit_voltage(b, soc)) * b.capacity_ah * 3600.0


def test_the_reference_deceleration_is_the_standard_cycles_mean() -> None:
    """config/ecms.yaml feedback.stop_reference_decel: the mean backward-difference
    deceleration of every decelerating sample of WLTC 3b, NEDC and JN1015, pooled."""
    neg = np.concatenate(
        [
            np.diff(c.speed)[np.diff(c.speed) < 0.0] / c.dt
            for c in (cycles.standard_cycle(n) for n in ("wltc3b", "nedc", "jn1015"))
        ]
    )
    assert neg.size == 1051
    assert DECEL == pytest.approx(-float(np.mean(neg)), abs=5e-4)


@pytest.mark.parametrize("kmh", [30.0, 70.0, 131.0])
def test_the_recovered_energy_obeys_the_energy_balance_of_the_stop(kmh: float) -> None:
    """Conservation, by hand: of the kinetic energy ½mv² the road load takes, over the stop
    at constant deceleration a (dt = du / a), c_r m g v² / (2a) (rolling) and
    ½ρ c_d A v⁴ / (4a) (drag); what is left passes the gearbox (η_gb) and the converter (η_mb)
    at most, less the auxiliary load over the stop's v / a seconds. The motor's loss and the
    battery's resistance take more, so E_rec lies below; above half of it where the motor's
    envelope does not limit (30 km/h: ~7 kW of braking)."""
    body, p = PT.params.body, PT.params
    v = kmh / 3.6
    a = DECEL
    m, g = body.mass, body.gravity
    w_roll = body.rolling_coefficient * m * g * v * v / (2.0 * a)
    w_drag = 0.5 * body.air_density * body.drag_coefficient * body.frontal_area * v**4 / (4 * a)
    braking = 0.5 * m * v * v - w_roll - w_drag
    bound = p.transmission.efficiency * p.converter_efficiency * braking - p.aux_power * v / a
    e_rec = stop_recovery(PT, 0.7, a).value(v) * _energy()
    assert 0.0 < e_rec < bound
    if kmh == 30.0:
        assert e_rec > 0.5 * bound


def test_the_recovered_energy_equals_the_stop_stepped_in_time() -> None:
    """E_rec(70 km/h), integrated over speed, against the same stop stepped in time through
    the powertrain model (4000 steps of ~9 ms, v(t) = v0 − a t at their midpoints, the most
    braking torque the motor takes at each step, −V_oc·I summed): the change of variable
    dt = du / a and the trapezoidal rule, within 0.2 %."""
    v0, a, n = 70.0 / 3.6, DECEL, 4000
    dt = v0 / a / n
    v = v0 - a * (np.arange(n) + 0.5) * dt
    d = PT.demand(v, np.full(n, -a), np.zeros(n))
    t_min, _ = PT.motor_torque_limits(d.shaft_speed, np.full(n, 0.7))
    ts = np.asarray(d.shaft_torque)
    assert np.all(ts < 0.0)  # braking throughout at this deceleration
    r = PT.evaluate(d.shaft_speed, ts, np.maximum(ts, t_min), 0.7)
    stepped = -float(np.sum(r.chemical_power)) * dt
    u, e = stop_energy(PT, 0.7, a, 40.0)
    assert float(np.interp(v0, u, e)) == pytest.approx(stepped, rel=2e-3)
    # the table (in SoC) is the same integral over the pack's energy at x_1
    assert stop_recovery(PT, 0.7, a).value(v0) == pytest.approx(stepped / _energy(), rel=2e-3)


def test_the_table_reaches_the_top_speed_and_rises_from_zero() -> None:
    rec = stop_recovery(PT, 0.7, DECEL)
    assert rec.speed[0] == 0.0 and rec.soc[0] == 0.0
    assert rec.speed[-1] >= top_speed(PT)
    # a faster stop brings back more up to where the drag alone nearly brakes at the reference
    # deceleration (~139 km/h for config/vehicle.yaml: there the auxiliary load outweighs
    # the little braking left)
    below = rec.speed <= 130.0 / 3.6
    assert np.all(np.diff(rec.soc[below]) >= 0.0)


def test_a_deceleration_that_is_not_positive_is_refused() -> None:
    with pytest.raises(ValueError, match="deceleration must be > 0"):
        stop_energy(PT, 0.7, 0.0, 10.0)
