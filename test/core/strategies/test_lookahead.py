"""The look-ahead plan and its strategies: the compiled plan equals the numpy reference bit for
bit, a preview is not the drive (types checked), the horizon's end condition by hand, the
route preview of a cycle by hand, and the run needs a preview."""

from __future__ import annotations

import pathlib
from dataclasses import dataclass, replace

import numpy as np
import pytest

from hev_ecms_ros.core import cycles
from hev_ecms_ros.core.cycles import RoutePreview
from hev_ecms_ros.core.ems import kernels, load_ecms_params
from hev_ecms_ros.core.ems.feedback import (
    StopRecovery,
    TerrainReference,
    stop_recovery,
    terrain_reference,
)
from hev_ecms_ros.core.ems.lookahead import end_condition, plan_lookahead
from hev_ecms_ros.core.powertrain import Powertrain, load_vehicle_params
from hev_ecms_ros.core.scenario import scenario_cycle

PT = Powertrain(load_vehicle_params())
P = load_ecms_params()


def _descent() -> tuple[cycles.DriveCycle, RoutePreview]:
    c = cycles.observed(scenario_cycle(1, road="descent"))
    return c, RoutePreview.from_cycle(c)


def _both(fn):  # type: ignore[no-untyped-def]
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(kernels.ENV, "numba")
        fast = fn()
        mp.setenv(kernels.ENV, "numpy")
        ref = fn()
    return fast, ref


@pytest.mark.slow
@pytest.mark.parametrize("n_candidates", [P.dp.n_candidates, 31])
def test_compiled_plan_equals_the_numpy_reference_bit_for_bit(n_candidates: int) -> None:
    c, preview = _descent()
    # a faster numpy DP; the reference's candidates and a subset of the ECMS's
    la = replace(P.lookahead, soc_step=0.002, n_candidates=n_candidates)
    p = replace(P, lookahead=la)
    d0 = float(cycles.travelled_distance(c.speed[:601], c.dt)[-1])
    for costate in ("update", "along_plan"):  # and the costate along the plan (tracked with it)
        pc = replace(p, lookahead=replace(la, costate=costate))
        fast, ref = _both(
            lambda pc=pc: plan_lookahead(PT, pc, c.speed[600:900], c.dt, 0.62, 0.7, preview, d0)
        )
        np.testing.assert_array_equal(fast.reference.distance, ref.reference.distance)
        np.testing.assert_array_equal(fast.reference.soc, ref.reference.soc)
        np.testing.assert_array_equal(fast.costate, ref.costate)
        assert np.isfinite(fast.costate).all()
        assert fast.beta_hat == ref.beta_hat and fast.fuel_energy == ref.fuel_energy
        assert fast.target_soc == ref.target_soc and fast.terminal_soc == ref.terminal_soc


@pytest.mark.slow
def test_lookahead_runs_equal_the_numpy_reference_bit_for_bit() -> None:
    from hev_ecms_ros.core.scenario.run import run_scenario

    c, _ = _descent()
    part = cycles.DriveCycle("part", c.time[:500], c.speed[:500], c.slope[:500], c.altitude[:500])
    # and with re-plans (lookahead.replan_s): the compiled segment cut at them
    # and with the costate along the plan (lookahead.costate)
    for name, replan_s, costate in (
        ("lookahead-oracle", 0.0, "update"),
        ("lookahead", 0.0, "update"),
        ("lookahead", 100.0, "update"),
        ("lookahead-oracle", 0.0, "along_plan"),
        ("lookahead", 100.0, "along_plan"),
    ):
        la = replace(P.lookahead, soc_step=0.002, replan_s=replan_s, costate=costate)
        p = replace(P, lookahead=la)
        fast, ref = _both(lambda n=name, p=p: run_scenario(part, PT, n, params=p, horizon_s=200.0))
        np.testing.assert_array_equal(fast.motor_torque, ref.motor_torque)
        np.testing.assert_array_equal(fast.beta, ref.beta)
        np.testing.assert_allclose(fast.soc, ref.soc, rtol=0.0, atol=1e-9)


def test_the_costate_along_the_plan_is_each_rows_slope_at_the_planned_soc() -> None:
    """dp.costate_along: row k's cell slope at the forward pass's SoC before sample k, the
    single-row dp.costate of every row (the numpy table, every node computed)."""
    from hev_ecms_ros.core.ems.dp import costate, costate_along

    p = P.dp
    g = int(np.floor((p.soc_max - p.soc_min) / p.soc_step + 1e-9)) + 1
    rng = np.random.default_rng(3)
    table = np.cumsum(rng.uniform(-1e6, 1e6, size=(6, g)), axis=1)
    table[1, :] = np.inf  # no finite cell: nan
    table[2, 101:] = np.inf  # the cell itself and the one above not finite: the one below
    table[3, :50] = -2e300  # the compiled pass's nodes outside its band (with ``outside``)
    soc = p.soc_min + p.soc_step * np.array([10.5, 40.0, 100.3, 49.2, 0.0, g - 1.0])
    got = costate_along(table, soc, p, outside=-1e200)
    for k in range(5):
        want = costate(np.where(table[k] <= -1e200, np.inf, table[k]), float(soc[k]), p)
        np.testing.assert_equal(got[k], want)
    assert np.isnan(got[1]) and np.isfinite(got[[0, 2, 3, 4]]).all()
    assert got[2] == (table[2, 100] - table[2, 99]) / p.soc_step
    assert got.size == 5  # the rows before every sample, not the terminal one


def test_the_feedback_tracks_the_plans_costate_along_it() -> None:
    """lookahead.costate along_plan: β of a sample at distance s is the plan's costate there
    plus k_p (x_plan(s) − SoC), clipped (the plan's costate at its first point is β̂); with
    update, β̂ + k_p (x_plan(s) − SoC)."""
    from hev_ecms_ros.core.onboard import OnboardEms

    c = cycles.observed(scenario_cycle(1, road="flat"))
    preview = RoutePreview.from_cycle(c)
    k0 = 600
    dist = cycles.travelled_distance(c.speed, c.dt)
    v = c.speed[k0 : k0 + 300]
    kp = P.feedback.kp
    lo, hi = P.ecms.beta_limits
    plans = {}
    for costate in ("update", "along_plan"):
        p = replace(P, lookahead=replace(P.lookahead, costate=costate))
        ems = OnboardEms(PT, p, 0.7, 1.0, "lookahead")
        ems.plan(0.62, v, True, preview, float(dist[k0]), "the TRUE future speed")
        plans[costate] = (ems, plan_lookahead(PT, p, v, 1.0, 0.62, 0.7, preview, float(dist[k0])))
    ems, plan = plans["along_plan"]
    _, plain = plans["update"]
    np.testing.assert_array_equal(plan.costate, plain.costate)
    assert plan.costate[0] == plan.beta_hat
    lam = plan.costate
    assert np.ptp(lam) > 0.05  # the costate moves along the plan
    for i in range(0, lam.size, 7):
        s = float(plan.reference.distance[i])
        for soc in (0.55, float(plain.reference.soc[i]), 0.66):
            want = min(max(lam[i] + kp * (plain.reference.soc[i] - soc), lo), hi)
            assert ems.beta_for(soc, 10.0, 0.0, s) == pytest.approx(want, abs=1e-9)
            upd = plans["update"][0]
            want = min(max(plain.beta_hat + kp * (plain.reference.soc[i] - soc), lo), hi)
            assert upd.beta_for(soc, 10.0, 0.0, s) == pytest.approx(want, abs=1e-9)


def test_the_gain_around_the_plan_is_lookahead_kp_where_set() -> None:
    """lookahead.kp: β = β̂ + lookahead.kp (x_plan(s) − SoC); null: feedback.kp. The other
    feedback strategies keep feedback.kp."""
    from hev_ecms_ros.core.onboard import OnboardEms

    road = RoutePreview("level", np.array([0.0, 1e4]), np.array([0.0, 0.0]))
    v = np.full(60, 10.0)
    lo, hi = P.ecms.beta_limits
    for kp, want_kp in ((None, P.feedback.kp), (45.0, 45.0)):
        p = replace(P, lookahead=replace(P.lookahead, kp=kp))
        ems = OnboardEms(PT, p, 0.7, 1.0, "lookahead")
        ems.plan(0.7, v, True, road, 0.0, "a hand speed")
        x = ems.reference.value(0.0, 300.0)
        for soc in (x - 0.01, x + 0.02):
            want = min(max(ems.beta_hat + want_kp * (x - soc), lo), hi)
            assert ems.beta_for(soc, 10.0, 0.0, 300.0) == pytest.approx(want, abs=1e-12)
        other = OnboardEms(PT, p, 0.7, 1.0, "aecms")
        assert other.law is not None and other.law.kp == P.feedback.kp


def test_the_costate_along_the_plan_needs_a_feedback_gain(tmp_path: pathlib.Path) -> None:
    from hev_ecms_ros.core.config import config_dir

    text = (config_dir() / "ecms.yaml").read_text()
    assert "  costate: update\n" in text and "  kp: 20.0\n" in text
    text = text.replace("  costate: update\n", "  costate: along_plan\n")
    (tmp_path / "ecms.yaml").write_text(text.replace("  kp: 20.0\n", "  kp: 0.0\n"))
    with pytest.raises(ValueError, match=r"along_plan .* needs feedback\.kp > 0"):
        load_ecms_params(tmp_path / "ecms.yaml")


def test_the_plans_candidates_must_be_a_subset_of_the_ecms() -> None:
    import copy

    from hev_ecms_ros.core.config import load_yaml
    from hev_ecms_ros.core.ems.params import parse_ecms_params

    data = copy.deepcopy(load_yaml("ecms"))
    data["ecms"]["n_candidates"] = 61  # torques every 1/60 of the motor's range
    for n, ok in ((61, True), (31, True), (21, True), (25, False), (41, False)):  # 60 / (n - 1)
        data["lookahead"]["n_candidates"] = n
        if ok:
            assert parse_ecms_params(copy.deepcopy(data)).lookahead.n_candidates == n
        else:
            with pytest.raises(ValueError, match=f"lookahead.n_candidates: {n} torques .* not a"):
                parse_ecms_params(copy.deepcopy(data))


def test_the_horizon_end_condition_by_hand() -> None:
    # a road that descends 100 m after the horizon's end: the plan ends the horizon lower by
    # the terrain reference of those 100 m; a level road ahead: back to x_1
    v = np.full(60, 10.0)  # 60 s at 10 m/s: the horizon ends 590 m on
    down = RoutePreview("hand", np.array([0.0, 1000.0, 3000.0]), np.array([200.0, 200.0, 100.0]))
    level = RoutePreview("hand", np.array([0.0, 3000.0]), np.array([200.0, 200.0]))
    f = P.feedback
    ref = terrain_reference(PT, 0.7, f.terrain_speed, f.terrain_grade)
    # the terrain term alone (the stop recovery of the end speed: the tests below)
    p = replace(P, lookahead=replace(P.lookahead, end_kinetic=False))
    plan = plan_lookahead(PT, p, v, 1.0, 0.7, 0.7, down, 0.0)
    assert plan.target_soc == pytest.approx(0.7 - ref.soc_per_m * 100.0, abs=1e-12)
    # 60 s cannot drain 13 pp (the pack's current limit): the plan drains, the penalty prices
    # the rest
    assert plan.target_soc < plan.terminal_soc < 0.7 - 0.01
    flat = plan_lookahead(PT, p, v, 1.0, 0.7, 0.7, level, 0.0)
    assert flat.target_soc == pytest.approx(0.7, abs=1e-12)
    assert np.all(np.diff(plan.reference.distance) > 0)
    assert plan.reference.distance[0] == 0.0 and plan.reference.distance[-1] == 590.0
    # the same plan from 1500 m on: the descent is inside the horizon's reach no more than
    # its end: 590 m on from 1500 m the road is at 200 - 100·1090/2000 m
    later = plan_lookahead(PT, p, v, 1.0, 0.7, 0.7, down, 1500.0)
    assert later.target_soc == pytest.approx(0.7 - ref.soc_per_m * (200 - 54.5 - 100), abs=1e-9)


def test_the_end_condition_with_the_stop_recovery_by_hand() -> None:
    """x_T = x_1 − ρ m g (h_end − h_low) / E − E_rec(v_end) / E on hand-made numbers: a
    reference of 1e-4 SoC per m (floor 0.37), a stop recovery of 0.2 pp per m/s; a route that
    descends 100 m after 1000 m. Moving at 10 m/s at 500 m: 0.7 − 0.01 − 0.02; at the route's
    end the vehicle stops there: x_1 whatever the speed; the floor holds."""
    ref = TerrainReference(0.7, 1e-4, 0.37, 0.9)
    rec = StopRecovery(np.array([0.0, 20.0]), np.array([0.0, 0.04]))
    down = RoutePreview("hand", np.array([0.0, 1000.0, 3000.0]), np.array([200.0, 200.0, 100.0]))
    assert end_condition(ref, None, down, 0.0, 500.0, 10.0) == pytest.approx(0.69, abs=1e-12)
    assert end_condition(ref, rec, down, 0.0, 500.0, 10.0) == pytest.approx(0.67, abs=1e-12)
    assert end_condition(ref, rec, down, 0.0, 500.0, 0.0) == pytest.approx(0.69, abs=1e-12)
    assert end_condition(ref, rec, down, 0.0, 3000.0, 10.0) == pytest.approx(0.7, abs=1e-12)
    # a plan from past the end (a route shorter than the drive) has no destination ahead
    assert end_condition(ref, rec, down, 3100.0, 3600.0, 10.0) == pytest.approx(0.68, abs=1e-12)
    steep = RoutePreview("hand", np.array([0.0, 1000.0, 9000.0]), np.array([3200.0, 3200.0, 0.0]))
    assert end_condition(ref, rec, steep, 0.0, 500.0, 10.0) == 0.37  # at the floor already
    near = TerrainReference(0.7, 1e-4, 0.68, 0.9)
    assert end_condition(near, rec, down, 0.0, 500.0, 10.0) == 0.68  # never below it


def test_the_plan_ends_lower_by_the_stop_recovery_of_its_end_speed() -> None:
    """lookahead.end_kinetic in the plan: 60 s at 10 m/s on a level road (590 m on) ends the
    horizon at x_1 − E_rec(10 m/s) / E (the powertrain's own stop recovery, at the reference
    deceleration); the same speed on a 300 m route reaches the destination: x_1."""
    p = replace(P, lookahead=replace(P.lookahead, end_kinetic=True))
    off = replace(P, lookahead=replace(P.lookahead, end_kinetic=False))
    v = np.full(60, 10.0)
    level = RoutePreview("hand", np.array([0.0, 3000.0]), np.array([200.0, 200.0]))
    rec = stop_recovery(PT, 0.7, P.feedback.stop_decel)
    assert 0.005 < rec.value(10.0) < 0.02  # a stop from 36 km/h: ~1 pp
    plan = plan_lookahead(PT, p, v, 1.0, 0.7, 0.7, level, 0.0)
    assert plan.target_soc == pytest.approx(0.7 - rec.value(10.0), abs=1e-12)
    assert plan_lookahead(PT, off, v, 1.0, 0.7, 0.7, level, 0.0).target_soc == 0.7
    short = RoutePreview("hand", np.array([0.0, 300.0]), np.array([200.0, 200.0]))
    cut = plan_lookahead(PT, p, v, 1.0, 0.7, 0.7, short, 0.0)
    assert cut.reference.distance[-1] >= 300.0 and cut.target_soc == 0.7


def test_a_plan_from_past_the_routes_end_is_the_plan_on_the_level_road_held_there() -> None:
    """A route shorter than the drive: past its end the preview holds its last altitude (a
    level road), so a plan from 3500 m along a 3000 m route is the plan on a level road that
    goes on at 100 m (x_T = x_1, less the stop recovery of its 10 m/s with
    ``lookahead.end_kinetic``: no destination ahead; 60 s at 10 m/s: 590 m, every slope 0),
    not one cut at the passed destination."""
    v = np.full(60, 10.0)
    short = RoutePreview("hand", np.array([0.0, 1000.0, 3000.0]), np.array([200.0, 200.0, 100.0]))
    level = RoutePreview("hand", np.array([0.0, 9000.0]), np.array([100.0, 100.0]))
    past = plan_lookahead(PT, P, v, 1.0, 0.65, 0.7, short, 3500.0)
    on = plan_lookahead(PT, P, v, 1.0, 0.65, 0.7, level, 3500.0)
    assert past.reference.distance[-1] == 3500.0 + 590.0 and np.all(past.slope == 0.0)
    kinetic = stop_recovery(PT, 0.7, P.feedback.stop_decel).value(10.0)
    assert past.target_soc == pytest.approx(0.7 - P.lookahead.end_kinetic * kinetic, abs=1e-12)
    np.testing.assert_array_equal(past.reference.soc, on.reference.soc)
    assert past.terminal_soc == on.terminal_soc and past.fuel_energy == on.fuel_energy


def test_a_preview_is_not_the_drive() -> None:
    c, preview = _descent()
    with pytest.raises(TypeError, match="expected a RoutePreview, got DriveCycle"):
        plan_lookahead(PT, P, c.speed[:60], 1.0, 0.7, 0.7, c, 0.0)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="speed: expected the speed samples ahead"):
        plan_lookahead(PT, P, preview, 1.0, 0.7, 0.7, preview, 0.0)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="speed: expected the speed samples ahead"):
        plan_lookahead(PT, P, c, 1.0, 0.7, 0.7, preview, 0.0)  # type: ignore[arg-type]
    # a preview has no speed nor time: nothing that reads the future drive can take one
    assert not isinstance(preview, cycles.DriveCycle)
    assert not hasattr(preview, "speed") and not hasattr(preview, "time")


def test_the_preview_of_a_cycle_by_hand() -> None:
    # 0, 10, 10, 0, 5 m/s at 1 s: distance 0, 10, 20, 20, 25 m (s[k] = s[k-1] + v[k]·dt); the
    # standing sample adds no point
    c = cycles.DriveCycle(
        "hand",
        np.arange(5.0),
        np.array([0.0, 10.0, 10.0, 0.0, 5.0]),
        altitude=np.array([100.0, 101.0, 102.0, 102.0, 101.5]),
    )
    p = RoutePreview.from_cycle(c)
    assert p.distance.tolist() == [0.0, 10.0, 20.0, 25.0]
    assert p.altitude.tolist() == [100.0, 101.0, 102.0, 101.5]
    assert float(p.altitude_at(15.0)) == pytest.approx(101.5)
    assert float(p.grade_at(22.0)) == pytest.approx(-0.1)
    # from 12 m on: 101.2 m there (101 + 0.1·2), the road only rises then falls to 101.5 m
    assert p.lowest_after(5.0) == pytest.approx(100.5)
    assert p.lowest_after(12.0) == pytest.approx(101.2)
    assert float(p.altitude_at(40.0)) == 101.5  # held past the end


def test_the_preview_of_a_creeping_cycle_with_a_receivers_altitude() -> None:
    """0, 0.5, 0.5, 10, 10 m/s: 0, 0.5, 1, 11, 21 m; the receiver's altitude 100, 101, 100,
    100.5, 101 m. 1 m over the first 0.5 m is no road (200 %): that point goes, the rest are
    within 30 % of the one before. A plan that creeps there (0.5 m/s from 0 m) runs: its
    slopes are the road's (on the raw altitude the creeping sample's grade is 2, asin of it
    none)."""
    c = cycles.DriveCycle(
        "creep",
        np.arange(5.0),
        np.array([0.0, 0.5, 0.5, 10.0, 10.0]),
        altitude=np.array([100.0, 101.0, 100.0, 100.5, 101.0]),
    )
    p = RoutePreview.from_cycle(c)
    assert p.distance.tolist() == [0.0, 1.0, 11.0, 21.0]
    assert p.altitude.tolist() == [100.0, 100.0, 100.5, 101.0]
    plan = plan_lookahead(PT, P, np.array([0.0, 0.5, 0.5, 0.5]), 1.0, 0.7, 0.7, p, 0.0)
    assert np.all(np.abs(plan.slope) <= np.arcsin(0.3))


def test_lookahead_needs_a_preview() -> None:
    from hev_ecms_ros.core.strategies import Problem, get_strategy

    c = cycles.wltc3b().window(0, 120)
    from hev_ecms_ros.core.onboard import UpdateSchedule

    problem = Problem(
        PT,
        c,
        PT.demand(c.speed, c.accel, c.slope),
        0.7,
        P,
        schedule=UpdateSchedule(60.0, 1.0, 0),
        prior=c,
    )
    with pytest.raises(ValueError, match="no route preview"):
        get_strategy("lookahead-oracle").run(problem)


def test_a_plan_that_keeps_the_reserve_ends_and_tracks_above_the_floor() -> None:
    """lookahead.keep_reserve: the floor is aecms-terrain's (soc_min + I_max·t / (3600 Q),
    feedback.terrain_reserve_s): a 400 m descent after the horizon's end asks for
    0.7 − ρ m g 400 m / E, below that floor, so the plan ends at the floor instead, and its
    SoC trajectory, the feedback's reference, never goes below it (also from a SoC below
    it); without it the end condition is the terrain reference's own."""
    from hev_ecms_ros.core.ems.feedback import terrain_reserve_soc

    v = np.full(60, 10.0)
    down = RoutePreview("hand", np.array([0.0, 1000.0, 5000.0]), np.array([400.0, 400.0, 0.0]))
    f = P.feedback
    ref = terrain_reference(PT, 0.7, f.terrain_speed, f.terrain_grade)
    floor = 0.3 + PT.params.battery.max_discharge_current * f.terrain_reserve / (3600.0 * 6.0)
    assert floor == pytest.approx(0.3 + terrain_reserve_soc(PT, f.terrain_reserve), abs=1e-15)
    assert 0.7 - ref.soc_per_m * 400.0 < floor  # the case asks for room below the floor
    keep = replace(P, lookahead=replace(P.lookahead, keep_reserve=True))
    plan = plan_lookahead(PT, keep, v, 1.0, floor + 0.01, 0.7, down, 0.0)
    assert plan.target_soc == pytest.approx(floor, abs=1e-12)
    assert np.min(plan.reference.soc) >= floor - 1e-12
    # from below the floor (the plan starts at the SoC now): the reference holds the floor
    low = plan_lookahead(PT, keep, v, 1.0, floor - 0.05, 0.7, down, 0.0)
    assert low.reference.soc[0] == floor and np.min(low.reference.soc) >= floor
    free = replace(P, lookahead=replace(P.lookahead, keep_reserve=False))
    assert plan_lookahead(PT, free, v, 1.0, floor + 0.01, 0.7, down, 0.0).target_soc == (
        pytest.approx(max(0.7 - ref.soc_per_m * 400.0, 0.3), abs=1e-12)
    )


def test_a_plan_that_reaches_the_route_end_holds_the_reserve_up_to_the_last_assist() -> None:
    """lookahead.release_reserve_at_end: on a level road that ends 1 200 m on, a plan from
    below the reserve floor to x_1 at the route's end holds the floor in the tracked SoC up to
    the last sample where the engine alone exceeds its full-load torque at the shaft (a hard
    acceleration, counted here from the demand and the full-load curve), and past it tracks
    the plan as solved (the plan without the reserve in its reference: the same DP, the same
    end condition x_1); a plan whose horizon ends before the route's end holds it throughout."""
    # 5 s at 8 m/s before the acceleration: the plan charges there (~0.3 pp/s), so a longer
    # lead-in would lift it above the floor before the last assist and leave nothing to release
    v = np.concatenate((np.full(5, 8.0), np.linspace(8.0, 20.0, 5), np.full(190, 20.0)))
    preview = RoutePreview("level", np.array([0.0, 1200.0]), np.array([100.0, 100.0]))
    longer = RoutePreview("level", np.array([0.0, 9000.0]), np.array([100.0, 100.0]))
    f = P.feedback
    floor = terrain_reference(PT, 0.7, f.terrain_speed, f.terrain_grade, f.terrain_reserve).soc_min
    s0 = floor - 0.05

    def plan(keep: bool, release: bool, pv: RoutePreview = preview):  # type: ignore[no-untyped-def]
        la = replace(P.lookahead, keep_reserve=keep, release_reserve_at_end=release)
        return plan_lookahead(PT, replace(P, lookahead=la), v, 1.0, s0, 0.7, pv, 0.0)

    released, held, free = plan(True, True), plan(True, False), plan(False, False)
    assert released.target_soc == held.target_soc == free.target_soc == pytest.approx(0.7)
    # the samples the plan kept (cut where the route ends), by hand: distance from the speed
    d = cycles.travelled_distance(v, 1.0)
    n = int(np.flatnonzero(d >= 1200.0)[0]) + 1
    assert released.reference.distance.size == n
    dem = PT.demand(v[:n], cycles.DriveCycle("v", np.arange(n, dtype=float), v[:n]).accel, 0.0)
    over = dem.shaft_torque > np.asarray(PT.engine_max_torque(dem.shaft_speed)) + 1e-6
    assert over.any() and not over[15:].any()  # the acceleration needs the motor, then not
    last = int(np.flatnonzero(over)[-1])
    k = np.arange(n)
    want = np.where(k <= last, held.reference.soc, free.reference.soc)
    np.testing.assert_array_equal(released.reference.soc, want)
    assert np.min(released.reference.soc[last + 1 :]) < floor  # the release does something
    assert np.min(held.reference.soc) >= floor
    # the same trace on a route that goes on: the floor held throughout
    on = plan(True, True, longer)
    np.testing.assert_array_equal(on.reference.soc, plan(True, False, longer).reference.soc)


@dataclass(frozen=True)
class _Shaft:
    shaft_speed: np.ndarray
    shaft_torque: np.ndarray


def test_the_spare_before_a_ceiling_contact_by_hand() -> None:
    """lookahead.ceiling_spare on a hand-built plan near the top (0.9): braking samples whose
    whole braking torque the motor takes (the most-charging split that burns no fuel; its SoC
    gain g from the plant's step) and two driving samples. A contact is a run of samples
    ending within one grid step (0.004) of the top that throws something away; there the
    plan's step falls short of g where SoC + g would pass the top. By hand: samples 1-5 end at
    or above 0.896 (the first contact; sample 1 from 0.8955 + g < 0.9 throws nothing away),
    sample 6 ends at 0.88, samples 7-8 the second contact."""
    from hev_ecms_ros.core.ems.lookahead import ceiling_contacts, tracked_before_ceiling

    brake, drive = -20.0, 40.0  # N·m at 200 rad/s: within the charge current near the top
    torque = np.array([brake, brake, brake, brake, drive, brake, drive, -5.0, brake])
    speed = np.full(9, 200.0)
    soc = np.array([0.895, 0.8955, 0.8995, 0.9, 0.9, 0.8999, 0.9, 0.88, 0.8998, 0.9])
    demand = _Shaft(speed, torque)
    # g: the pure regenerative step from each planned SoC (motor torque = shaft torque; more
    # negative needs the engine, less leaves torque to the friction brake)
    step = PT.evaluate(speed, torque, torque, soc[:9], 1.0)
    ok = (np.asarray(step.violation) & ~64) == 0  # feasible but for the SoC window
    assert ok[torque < 0].all() and (step.fuel_rate[torque < 0] == 0).all()
    g = step.soc_next - soc[:9]
    assert 0.0 < g[1] < 0.9 - 0.8955 and soc[2] + g[2] > 0.9  # 1 fits under the top, 2 not
    want_w = np.zeros(9)
    for k in (2, 3, 5, 8):
        want_w[k] = soc[k] + g[k] - soc[k + 1]
    assert (want_w[[2, 3, 5, 8]] > 0).all()
    la = P.lookahead
    c = ceiling_contacts(PT, demand, soc, 0.9, 0.004, la.n_candidates, 1.0)
    np.testing.assert_allclose(c.thrown_away, want_w, rtol=0, atol=1e-15)
    assert list(c.start) == [1, 7] and list(c.end) == [5, 8]
    spare = np.zeros(9)
    for k in range(9):
        end = 5 if k <= 5 else 8
        spare[k] = want_w[k : end + 1].sum()
    x = tracked_before_ceiling(PT, "thrown_away", demand, soc, 0.85, 0.9, 0.004, 0.3, 1.0, la)
    np.testing.assert_allclose(x, soc[:9] - spare, rtol=0, atol=1e-15)
    # the window's bottom bounds it (a bottom above x_plan - spare at sample 0)
    bottom = float(soc[0] - spare[0] / 2)
    low = tracked_before_ceiling(PT, "thrown_away", demand, soc, 0.85, 0.9, 0.004, bottom, 1.0, la)
    assert low[0] == bottom
    # no_rise: min(plan, SoC now) before the first contact (sample 1) only
    x = tracked_before_ceiling(PT, "no_rise", demand, soc, 0.85, 0.9, 0.004, 0.3, 1.0, la)
    np.testing.assert_array_equal(x, np.concatenate(([0.85], soc[1:9])))
    # a plan that stays a grid step below the top throws nothing away: the plan as solved
    below = soc - 0.02
    x = tracked_before_ceiling(PT, "thrown_away", demand, below, 0.85, 0.9, 0.004, 0.3, 1.0, la)
    np.testing.assert_array_equal(x, below[:9])


def test_the_plan_without_a_ceiling_spare_is_the_plan_as_solved() -> None:
    """lookahead.ceiling_spare none (and no reserve): the reference is the plan's own SoC
    before each sample (``dp.solve_dp`` on the plan's grid, from the SoC now to x_T); with
    thrown_away the same plan's reference lies at or below it, lower before a contact, and
    equal past the plan's last one."""
    from hev_ecms_ros.core.ems.dp import solve_dp

    c, preview = _descent()
    k0, s0 = 400, 0.9  # scenario 1 descent from t = 400 s at the top: braking ahead on it
    v = c.speed[k0 : k0 + 300]
    d0 = float(cycles.travelled_distance(c.speed, 1.0)[k0])

    def plan(mode: str):  # type: ignore[no-untyped-def]
        la = replace(P.lookahead, keep_reserve=False, ceiling_spare=mode)
        return plan_lookahead(PT, replace(P, lookahead=la), v, 1.0, s0, 0.7, preview, d0)

    none, spare = plan("none"), plan("thrown_away")
    d = d0 + cycles.travelled_distance(v, 1.0)
    _, slope = preview.along(d)
    cyc = cycles.DriveCycle("v", np.arange(v.size, dtype=float), v, slope)
    dem = PT.demand(cyc.speed, cyc.accel, cyc.slope)
    la = P.lookahead
    dp = replace(P.dp, soc_step=la.soc_step, n_candidates=la.n_candidates)
    start = float(none.reference.soc[0])  # the grid's top node (0.9 to rounding)
    assert start == pytest.approx(s0, abs=1e-12)
    res = solve_dp(PT, dem, start, dp, target_soc=none.target_soc, dt=1.0)
    keep = np.concatenate(([True], np.diff(d) > 0))
    np.testing.assert_array_equal(none.reference.soc, res.soc[: v.size][keep])
    assert np.max(res.soc) >= 0.9 - 1e-9  # the case meets the top
    assert (spare.reference.soc <= none.reference.soc).all()
    lower = np.flatnonzero(spare.reference.soc < none.reference.soc)
    assert lower.size
    np.testing.assert_array_equal(
        spare.reference.soc[lower[-1] + 1 :], none.reference.soc[lower[-1] + 1 :]
    )


def test_a_replan_is_the_plan_on_the_rest_of_the_update_speed_from_the_measured_soc() -> None:
    """lookahead.replan_s: every replan_s s after the update sample (not at it, and not with
    fewer than 2 of the update's samples left) the plan is solved again from the SoC then, at
    the distance then, on the rest of the same speed (the same horizon end); the re-plan's SoC
    is the reference and its costate β̂. A re-plan never replaces the update's speed: a second
    one still plans on the rest of it."""
    from hev_ecms_ros.core.onboard import OnboardEms

    c, preview = _descent()
    k0 = 600
    v = c.speed[k0 : k0 + 300].copy()
    dist = cycles.travelled_distance(c.speed, c.dt)
    p = replace(P, lookahead=replace(P.lookahead, replan_s=40.0))
    ems = OnboardEms(PT, p, 0.7, 1.0, "lookahead")
    with pytest.raises(ValueError, match="no plan to re-solve"):
        ems.replan(0.6, 40, float(dist[k0 + 40]))
    assert not ems.replan_due(40)  # no plan yet
    ems.plan(0.62, v, True, preview, float(dist[k0]), "the TRUE future speed")
    whole = ems.reference
    assert [m for m in range(400) if ems.replan_due(m)] == [40, 80, 120, 160, 200, 240, 280]
    for m, soc in ((80, 0.55), (160, 0.66)):
        up = ems.replan(soc, m, float(dist[k0 + m]))
        alone = plan_lookahead(PT, p, v[m:], 1.0, soc, 0.7, preview, float(dist[k0 + m]))
        np.testing.assert_array_equal(ems.reference.soc, alone.reference.soc)
        np.testing.assert_array_equal(ems.reference.distance, alone.reference.distance)
        assert ems.beta_hat == alone.beta_hat == up.beta_hat
        assert f"from +{m:g} s" in up.reason
        # on the true speed the re-plan ends where the update's plan ends (to rounding)
        assert ems.reference.distance[-1] == pytest.approx(whole.distance[-1], rel=1e-12)
        assert ems.reference.soc[0] == pytest.approx(soc, abs=P.lookahead.soc_step)
    # 299 samples left at offset 1 with a 1 s period: the last re-plan leaves 2 samples
    ones = OnboardEms(
        PT, replace(P, lookahead=replace(P.lookahead, replan_s=1.0)), 0.7, 1.0, "lookahead"
    )
    ones.plan(0.62, v, True, preview, float(dist[k0]), "the TRUE future speed")
    due = [m for m in range(301) if ones.replan_due(m)]
    assert due[0] == 1 and due[-1] == 298 and len(due) == 298
    # off (0): never
    no_replan = replace(P, lookahead=replace(P.lookahead, replan_s=0.0))
    off = OnboardEms(PT, no_replan, 0.7, 1.0, "lookahead")
    off.plan(0.62, v, True, preview, float(dist[k0]), "the TRUE future speed")
    assert not any(off.replan_due(m) for m in range(301))


def test_a_replan_with_no_admissible_trajectory_keeps_the_plan_tracked() -> None:
    """The pack at the window's bottom at standstill: the auxiliary load discharges it at
    every step, so the plan's DP has no admissible trajectory from there; a re-plan then keeps
    the plan it tracked (and β̂), with the reason, rather than stopping the run."""
    from hev_ecms_ros.core.ems.dp import NoAdmissibleTrajectory
    from hev_ecms_ros.core.onboard import OnboardEms

    v = np.concatenate([np.full(40, 10.0), np.zeros(40)])
    road = RoutePreview("level", np.array([0.0, 1e4]), np.array([0.0, 0.0]))
    p = replace(P, lookahead=replace(P.lookahead, replan_s=40.0))
    with pytest.raises(NoAdmissibleTrajectory, match="no admissible trajectory"):
        plan_lookahead(PT, p, v[40:], 1.0, P.dp.soc_min, 0.7, road, 400.0)
    ems = OnboardEms(PT, p, 0.7, 1.0, "lookahead")
    ems.plan(0.5, v, True, road, 0.0, "a hand speed")
    reference, beta_hat = ems.reference, ems.beta_hat
    up = ems.replan(P.dp.soc_min, 40, 400.0)
    assert ems.reference is reference and ems.beta_hat == beta_hat == up.beta
    assert not up.solved and "previous reference kept" in up.reason


def test_an_update_plan_with_no_admissible_trajectory_keeps_the_reference() -> None:
    """The same case at an update: the update's plan cannot be solved from the window's bottom
    with a standstill ahead, so the run keeps the SoC reference and β̂ it had (here the
    initial ones), says why, and has no plan to re-solve before the next update."""
    from hev_ecms_ros.core.onboard import OnboardEms

    v = np.zeros(40)
    road = RoutePreview("level", np.array([0.0, 1e4]), np.array([0.0, 0.0]))
    p = replace(P, lookahead=replace(P.lookahead, replan_s=10.0))
    ems = OnboardEms(PT, p, 0.7, 1.0, "lookahead")
    reference, beta_hat = ems.reference, ems.beta_hat
    up = ems.plan(P.dp.soc_min, v, True, road, 400.0, "a hand speed")
    assert ems.reference is reference and ems.beta_hat == beta_hat == up.beta
    assert not up.solved and "no admissible trajectory" in up.reason
    assert "previous reference kept" in up.reason
    assert not ems.replan_due(10)


def test_replan_final_s_re_plans_only_a_plan_that_reaches_the_routes_end() -> None:
    """lookahead.replan_final_s: the re-plan period within an update whose plan ends at the
    route's end (here 40 s), replan_s's elsewhere (here none). 100 s at 10 m/s from 0 m ends
    at 990 m: on a 990 m route it reaches the destination, on a 5 km route it does not."""
    from hev_ecms_ros.core.onboard import OnboardEms

    v = np.full(100, 10.0)
    short = RoutePreview("short", np.array([0.0, 990.0]), np.array([0.0, 0.0]))
    long = RoutePreview("long", np.array([0.0, 5000.0]), np.array([0.0, 0.0]))
    p = replace(P, lookahead=replace(P.lookahead, replan_s=0.0, replan_final_s=40.0))
    ems = OnboardEms(PT, p, 0.7, 1.0, "lookahead")
    ems.plan(0.7, v, True, short, 0.0, "a hand speed")
    assert ems.planned is not None and ems.planned.reaches_end
    assert [m for m in range(101) if ems.replan_due(m)] == [40, 80]
    ems.plan(0.7, v, True, long, 0.0, "a hand speed")
    assert ems.planned is not None and not ems.planned.reaches_end
    assert not any(ems.replan_due(m) for m in range(101))
    # 0: replan_s's period there too (here 30 s, on both routes)
    both = replace(P, lookahead=replace(P.lookahead, replan_s=30.0, replan_final_s=0.0))
    for road in (short, long):
        e = OnboardEms(PT, both, 0.7, 1.0, "lookahead")
        e.plan(0.7, v, True, road, 0.0, "a hand speed")
        assert [m for m in range(101) if e.replan_due(m)] == [30, 60, 90]


def test_extend_to_end_plans_the_oracle_to_the_trips_end() -> None:
    """lookahead.extend_to_end: with H = 200 s a 500-sample trip updates at 0, 200 and 400 s;
    the horizon from 200 s ends 100 s before the trip's end (less than one update period), so
    that plan runs on the true speed to the end (300 samples) and aims at x_1 there; the
    others are unchanged."""
    from hev_ecms_ros.core.scenario.run import run_scenario

    c, _ = _descent()
    part = cycles.DriveCycle("part", c.time[:500], c.speed[:500], c.slope[:500], c.altitude[:500])
    reasons = {}
    for on in (False, True):
        la = replace(P.lookahead, soc_step=0.004, extend_to_end=on)
        run = run_scenario(part, PT, "lookahead-oracle", params=replace(P, lookahead=la),
                           horizon_s=200.0)  # fmt: skip
        reasons[on] = [e.reason for e in run.beta_log]
    assert len(reasons[True]) == len(reasons[False]) == 3
    assert reasons[True][0] == reasons[False][0] and reasons[True][2] == reasons[False][2]
    # the plan from 200 s: to the trip's end (standstill at the route's end) its target is x_1;
    # to 400 s (7.1 m/s, the road lower ahead) the end condition's lower SoC
    assert "-> target 70.00 %" in reasons[True][1]
    assert "-> target 70.00 %" not in reasons[False][1]
