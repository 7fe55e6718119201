"""Integral action on lookahead's tracking error (``feedback.IntegralAction``,
``lookahead.integral_time_s``): the PI law by hand over a few samples (I's update, its hold at
the β limits and the window edges), the compiled kernel's law equal to it, numba == numpy on a
run, the plan resetting I, the ecms node's step equal to the offline run with it on, and the
other laws untouched."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from hev_ecms_ros.core import cycles
from hev_ecms_ros.core.cycles import RoutePreview
from hev_ecms_ros.core.ems import kernels, load_ecms_params
from hev_ecms_ros.core.ems.feedback import (
    NO_INTEGRAL,
    IntegralAction,
    feedback_beta,
    feedback_step,
    integral_action,
)
from hev_ecms_ros.core.ems.params import parse_ecms_params
from hev_ecms_ros.core.onboard import OnboardEms
from hev_ecms_ros.core.powertrain import Powertrain, load_vehicle_params
from hev_ecms_ros.core.scenario import scenario_cycle

PT = Powertrain(load_vehicle_params())
P = load_ecms_params()
KP = 20.0
LIMITS = (1.0, 6.0)
# T_i = 100 s at dt = 1 s: k_i = 20 / 100 = 0.2 per unit SoC per sample; window 30-90 %,
# edge 0.4 pp
IA = IntegralAction.build(KP, 100.0, 1.0, (0.30, 0.90), 0.004)

# (β̂, x_ref, SoC) per sample, and by hand: e = x_ref - SoC, raw = β̂ + 20 e + I, β = raw
# clipped to [1, 6], I after = I + 0.2 e unless held
HAND = [
    # e = +0.10: raw = 1 + 2 + 0 = 3; I = 0.02
    ((1.0, 0.80, 0.70), 3.0, 0.02),
    # e = +0.05: raw = 1 + 1 + 0.02 = 2.02; I = 0.02 + 0.01 = 0.03
    ((1.0, 0.80, 0.75), 2.02, 0.03),
    # e = +0.30: raw = 1 + 6 + 0.03 = 7.03 > 6, and e asks for more: clipped to 6, I held
    ((1.0, 0.80, 0.50), 6.0, 0.03),
    # e = -0.10: raw = 1 - 2 + 0.03 = -0.97 < 1, e asks for less: clipped to 1, I held
    ((1.0, 0.50, 0.60), 1.0, 0.03),
    # e = -0.02: raw = 6 - 0.4 + 0.03 = 5.63, inside: I = 0.03 - 0.004 = 0.026
    ((6.0, 0.60, 0.62), 5.63, 0.026),
    # e = -0.01 with raw = 6.5 - 0.2 + 0.026 = 6.326 > 6: clipped, but e pulls β back
    # inside, so I integrates: 0.026 - 0.002 = 0.024
    ((6.5, 0.70, 0.71), 6.0, 0.024),
    # SoC 89.8 % >= 90 - 0.4 %, e = +0.002 asks for charge the window refuses: I held;
    # raw = 1 + 0.04 + 0.024 = 1.064
    ((1.0, 0.90, 0.898), 1.064, 0.024),
    # at the same top edge e = -0.048 asks for discharge, which the window allows:
    # raw = 3 - 0.96 + 0.024 = 2.064; I = 0.024 - 0.0096 = 0.0144
    ((3.0, 0.85, 0.898), 2.064, 0.0144),
    # SoC 30.2 % <= 30 + 0.4 %, e = -0.002 asks for discharge: I held; raw = 3 - 0.04 + 0.0144
    ((3.0, 0.30, 0.302), 2.9744, 0.0144),
    # just above the bottom edge (30.5 %) the same e integrates: 0.0144 - 0.0004 = 0.014
    ((3.0, 0.303, 0.305), 2.9744, 0.014),
]


def _walk(step: Any) -> list[tuple[float, float]]:
    out, i = [], 0.0
    for (beta_hat, ref, soc), _, _ in HAND:
        beta, i = step(beta_hat, i, soc, 0.0, ref)
        out.append((beta, i))
    return out


def _python(beta_hat: float, i: float, soc: float, v: float, ref: float) -> tuple[float, float]:
    return feedback_step(beta_hat, i, soc, v, ref, KP, 0.0, LIMITS[0], LIMITS[1], IA)


def test_the_pi_law_by_hand() -> None:
    assert IA.per_sample == pytest.approx(0.2, rel=1e-15)
    for (beta, i), (_, beta_hand, i_hand) in zip(_walk(_python), HAND, strict=True):
        assert beta == pytest.approx(beta_hand, abs=1e-12)
        assert i == pytest.approx(i_hand, abs=1e-12)


def test_the_compiled_law_equals_the_python_law_bit_for_bit() -> None:
    feedback = kernels._jit().runs._feedback
    fb = kernels.FeedbackGains(
        KP, 0.0, LIMITS[0], LIMITS[1], IA.per_sample, IA.soc_min, IA.soc_max, IA.edge
    )

    def compiled(beta_hat: float, i: float, soc: float, v: float, ref: float) -> Any:
        return feedback(beta_hat, i, soc, v, ref, fb)

    assert _walk(compiled) == _walk(_python)


def test_without_integral_action_the_law_is_the_proportional_one_bit_for_bit() -> None:
    rng = np.random.default_rng(3)
    for beta_hat, soc, ref, v in rng.uniform((0.5, 0.3, 0.3, 0.0), (6.5, 0.9, 0.9, 30.0), (200, 4)):
        beta, i = feedback_step(beta_hat, 0.0, soc, v, ref, KP, 1e-4, 1.0, 6.0, NO_INTEGRAL)
        assert beta == feedback_beta(beta_hat, soc, v, ref, KP, 1e-4, 1.0, 6.0)
        assert i == 0.0
    assert integral_action(PT, KP, 0.0, 1.0, 0.004) is NO_INTEGRAL


def test_the_integral_time_is_checked() -> None:
    from hev_ecms_ros.core.config import load_yaml

    data = load_yaml("ecms")
    data["lookahead"]["integral_time_s"] = -10.0
    with pytest.raises(ValueError, match=r"lookahead.integral_time_s: must be >= 0"):
        parse_ecms_params(data)
    del data["lookahead"]["integral_time_s"]
    with pytest.raises(ValueError, match=r"missing key.*integral_time_s"):
        parse_ecms_params(data)


def _with_integral(t_i: float) -> Any:
    return replace(P, lookahead=replace(P.lookahead, soc_step=0.002, integral_time_s=t_i))


def _part() -> cycles.DriveCycle:
    c = cycles.observed(scenario_cycle(1, road="descent"))
    return cycles.DriveCycle("part", c.time[:500], c.speed[:500], c.slope[:500], c.altitude[:500])


def test_only_lookahead_carries_it_and_a_plan_resets_it() -> None:
    p = _with_integral(50.0)
    for name in ("aecms", "aecms-terrain", "predictive"):
        law = OnboardEms(PT, p, 0.7, 1.0, name).law
        assert law is not None and law.integral is NO_INTEGRAL
    ems = OnboardEms(PT, p, 0.7, 1.0, "lookahead")
    assert ems.law is not None
    assert ems.law.integral.per_sample == pytest.approx(20.0 / 50.0, rel=1e-15)
    assert (ems.law.integral.soc_min, ems.law.integral.soc_max) == (0.3, 0.9)
    assert ems.law.integral.edge == 0.002  # the plan's SoC step
    ems.integral = 0.5
    road = RoutePreview("level", np.array([0.0, 1e4]), np.array([0.0, 0.0]))
    ems.plan(0.7, np.full(100, 10.0), True, road, 0.0, "a level road")
    assert ems.integral == 0.0


@pytest.mark.slow
def test_lookahead_with_integral_action_numba_equals_numpy() -> None:
    from hev_ecms_ros.core.scenario.run import run_scenario

    part = _part()
    runs = {}
    for t_i in (0.0, 50.0):
        p = _with_integral(t_i)
        for backend in kernels.BACKENDS:
            with pytest.MonkeyPatch.context() as mp:
                mp.setenv(kernels.ENV, backend)
                runs[t_i, backend] = run_scenario(
                    part, PT, "lookahead-oracle", params=p, horizon_s=200.0
                )
    fast, ref = runs[50.0, "numba"], runs[50.0, "numpy"]
    np.testing.assert_array_equal(fast.motor_torque, ref.motor_torque)
    np.testing.assert_array_equal(fast.beta, ref.beta)
    np.testing.assert_allclose(fast.soc, ref.soc, rtol=0.0, atol=1e-9)
    # the integral acts: the run is not the proportional law's
    assert np.max(np.abs(fast.beta - runs[0.0, "numba"].beta)) > 0.05


def test_the_ecms_node_step_with_integral_action_equals_the_offline_run() -> None:
    """The ecms node's step (``EmsSequencer``) for ``lookahead`` with T_i = 50 s, fed 900 s of
    scenario 1 on the pass route (H = 300 s) as the graph feeds it, chooses the offline run's
    β and motor torque of every sample bit for bit; the proportional law's β differs."""
    from hev_ecms_ros.core.onboard import EmsSequencer, UpdateSchedule
    from hev_ecms_ros.core.onboard.ems import BetaUpdated, Split
    from hev_ecms_ros.core.scenario.run import run_scenario

    s_ns, t0 = 1_000_000_000, 1_700_000_000 * 1_000_000_000
    c = scenario_cycle(1, road="pass").window(0, 900)
    p = replace(P, lookahead=replace(P.lookahead, integral_time_s=50.0))
    run = {
        t_i: run_scenario(
            c,
            PT,
            "lookahead",
            horizon_s=300.0,
            params=replace(P, lookahead=replace(P.lookahead, integral_time_s=t_i)),
            keep_predictions=True,
        )
        for t_i in (0.0, 50.0)
    }
    off = run[50.0]
    assert np.max(np.abs(off.beta - run[0.0].beta)) > 0.05
    ems = OnboardEms(PT, p, 0.7, 1.0, "lookahead")
    schedule = UpdateSchedule(300.0, 1.0, p.predictive.base_seed, min_steps=1)
    seq = EmsSequencer(ems, schedule)
    distance = cycles.travelled_distance(c.speed, c.dt)
    betas: list[float] = []
    torques: list[float] = []

    def take(events: list[Any]) -> None:
        for e in events:
            assert isinstance(e, BetaUpdated | Split), e
            if isinstance(e, Split):
                betas.append(e.beta)
                torques.append(e.split.motor_torque)

    take(seq.add_preview(RoutePreview.from_cycle(c)))
    for k in range(c.n_samples):
        ns = t0 + k * s_ns
        if k % 300 == 0:
            entry = off.beta_log[k // 300]
            assert entry.prediction is not None
            take(seq.add_prediction(entry.prediction, entry.valid, 1))
        d = (float(c.speed[k]), float(c.accel[k]), float(c.slope[k]), float(distance[k]))
        take(seq.add_demand(ns, ns * 1e-9, *d))
        take(seq.add_soc(ns, ns * 1e-9, float(off.soc[k])))
    assert len(betas) == c.n_samples
    np.testing.assert_array_equal(betas, off.beta)
    np.testing.assert_array_equal(torques, off.motor_torque)
    assert math.isfinite(ems.integral) and ems.integral != 0.0
