"""The per-node onboard steps (GnssHistory, OnboardPredictor, EmsSequencer, OnboardPlant) against
hand-written sequences and against the pieces called directly, in the order the ordering rule
of ``core.onboard`` prescribes; message arrival order must not change what a step gives."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pytest

from hev_ecms_ros.core import cycles
from hev_ecms_ros.core.cycles import RoutePreview
from hev_ecms_ros.core.ems import (
    beta_from_prediction,
    ecms_step,
    feedback_beta,
    load_ecms_params,
)
from hev_ecms_ros.core.onboard import (
    BetaUpdated,
    DemandSample,
    EmsSequencer,
    Fallback,
    GnssHistory,
    OnboardEms,
    OnboardHistory,
    OnboardPlant,
    OnboardPredictor,
    PlantSample,
    Quality,
    Rejected,
    Skipped,
    Split,
    UpdateSchedule,
    Window,
)
from hev_ecms_ros.core.powertrain import Powertrain
from hev_ecms_ros.core.powertrain.plant_model import Plant
from test.core.ems.fakes import FakePowertrain, short_cycle

S = 1_000_000_000  # ns per s
T0 = 1_700_000_000 * S


def _kinds(events: list[Any]) -> list[str]:
    return [type(e).__name__ for e in events]


# --- history step ----------------------------------------------------------------------------
def _prior(n: int) -> cycles.DriveCycle:
    return cycles.DriveCycle("prior", np.arange(float(n)), 100.0 + np.arange(float(n)))


def test_gnss_history_pairs_then_windows_before_the_update_sample():
    h = GnssHistory(UpdateSchedule(2.0, 1.0), 2.0, _prior(10))  # window 4 samples
    # sample 0: the velocity first, then the fix: the pair releases window 0, then the demand
    assert h.add_velocity(T0, (3.0, 4.0, 0.0)) == []
    out = h.add_fix(T0, 50.0, 0)
    assert _kinds(out) == ["Window", "DemandSample"]
    w0 = out[0]
    assert isinstance(w0, Window) and w0.update == 0
    assert w0.origin_ns == T0  # drive time 0 is the first sample's stamp
    np.testing.assert_array_equal(w0.cycle.speed, [106.0, 107.0, 108.0, 109.0])
    np.testing.assert_array_equal(w0.cycle.time, [-4.0, -3.0, -2.0, -1.0])
    d0 = out[1]
    assert isinstance(d0, DemandSample) and (d0.k, d0.speed, d0.accel) == (0, 5.0, 0.0)
    # sample 1: fix first
    assert h.add_fix(T0 + S, 50.0, 0) == []
    (d1,) = h.add_velocity(T0 + S, (6.0, 8.0, 0.0))
    assert isinstance(d1, DemandSample) and (d1.k, d1.speed, d1.accel) == (1, 10.0, 5.0)
    # distance travelled: 0 at the first sample, then + v·dt (10 m at 10 m/s over 1 s)
    assert (d0.distance, d1.distance) == (0.0, 10.0)
    # sample 2 starts update 1: its window holds the samples before it (prior tail, 0, 1)
    h.add_fix(T0 + 2 * S, 50.0, 0)
    out = h.add_velocity(T0 + 2 * S, (0.0, 0.0, 0.0))
    assert _kinds(out) == ["Window", "DemandSample"]
    assert out[0].update == 1  # type: ignore[union-attr]
    assert out[1].distance == 10.0  # type: ignore[union-attr]  # standing: no distance added
    assert out[0].origin_ns == T0  # type: ignore[union-attr]
    np.testing.assert_array_equal(out[0].cycle.speed, [108.0, 109.0, 5.0, 10.0])  # type: ignore[union-attr]
    np.testing.assert_array_equal(out[0].cycle.time, [-2.0, -1.0, 0.0, 1.0])  # type: ignore[union-attr]


def test_gnss_history_answers_every_sample_and_rejects_only_stale_ones():
    # no limits (the default): nothing is implausible and no gap is bridged
    h = GnssHistory(UpdateSchedule(60.0, 1.0), 2.0, None, max_unpaired=5)
    out = h.add_fix(T0, 10.0, 0) + h.add_velocity(T0, (2.0, 0.0, 0.0))
    assert _kinds(out) == ["Fallback", "DemandSample"]  # no prior: no window at update 0
    assert "no history window at update 0" in out[0].reason  # type: ignore[union-attr]
    # a sample without a fix (status -1) is answered with the held speed (hold limit 0 s: the
    # last good speed is 1 s old, so it is skipped), the next one starts after the gap
    out = h.add_fix(T0 + S, 10.0, -1) + h.add_velocity(T0 + S, (9.0, 0.0, 0.0))
    assert _kinds(out) == ["Repaired", "Repaired", "DemandSample"]
    assert [e.kind for e in out[:2]] == ["no_fix", "skipped"]  # type: ignore[union-attr]
    assert out[2].quality == Quality.SKIPPED  # type: ignore[union-attr]
    out = h.add_fix(T0 + 2 * S, 10.0, 0) + h.add_velocity(T0 + 2 * S, (4.0, 0.0, 0.0))
    (d,) = out
    assert isinstance(d, DemandSample) and (d.k, d.accel) == (2, 0.0)  # after the skipped one
    assert d.quality == Quality.AFTER_GAP
    # a message older than the last answered sample, and one that can no longer pair
    stale = h.add_velocity(T0 + S, (1.0, 0.0, 0.0))
    assert _kinds(stale) == ["Rejected"] and "not after" in stale[0].reason  # type: ignore[union-attr]
    h.add_fix(T0 + 3 * S, 10.0, 0)  # its velocity never comes
    out = h.add_fix(T0 + 4 * S, 10.0, 0) + h.add_velocity(T0 + 4 * S, (4.0, 0.0, 0.0))
    assert _kinds(out) == ["Rejected", "Repaired", "DemandSample"]
    assert "unpaired" in out[0].reason  # type: ignore[union-attr]
    assert out[1].kind == "dropout" and out[2].quality == Quality.AFTER_GAP  # type: ignore[union-attr]


def test_gnss_history_from_config_uses_the_scenario_prior():
    h = GnssHistory.from_config(900.0, 1.0)
    p = load_ecms_params().predictive
    assert h.schedule == UpdateSchedule(900.0, 1.0, p.base_seed)
    assert h.history.window_s == p.history_factor * 900.0
    assert h.history.ready() == (p.prior == "database")
    with pytest.raises(ValueError, match="multiple of dt"):
        GnssHistory.from_config(900.5, 1.0)


# --- predictor step --------------------------------------------------------------------------
@dataclass
class RecordingPredictor:
    """Returns the window's last 3 samples as the 'prediction' and records each call."""

    calls: list[tuple[float, float, int]]

    def predict(self, history: cycles.DriveCycle, horizon_s: float, seed: int, /) -> Any:
        self.calls.append((float(history.time[-1]), horizon_s, seed))
        return replace_cycle(history.window(history.n_samples - 3, history.n_samples), seed)


def replace_cycle(c: cycles.DriveCycle, seed: int) -> Any:
    @dataclass(frozen=True)
    class P:
        cycle: cycles.DriveCycle
        valid: bool
        tries: int
        seed: int

    return P(c, True, 1, seed)


def test_onboard_predictor_seeds_by_the_window_update():
    rec = RecordingPredictor([])
    op = OnboardPredictor(rec, 60.0, base_seed=1000)
    s = UpdateSchedule(60.0, 1.0)
    for j in (0, 1, 4):
        w = cycles.DriveCycle("w", s.window_time(s.update_sample(j), 120), np.ones(120))
        f = op.predict(w)
        assert (f.update, f.seed) == (j, 1000 + j)
    assert rec.calls == [(-1.0, 60.0, 1000), (59.0, 60.0, 1001), (239.0, 60.0, 1004)]
    off = cycles.DriveCycle("w", np.arange(10.0, 130.0), np.ones(120))  # ends at 129 s
    with pytest.raises(ValueError, match="not at an update"):
        op.predict(off)
    assert op.forecast(off, 7).seed == 1007  # the strategy names j itself


def test_onboard_predictor_warm_up_predicts_once_and_changes_no_prediction():
    """The predictor node's warm-up is one discarded prediction (a 2H s window) and leaves every
    later prediction as it would be without it (the real predictor: same seed, same cycle)."""
    rec = RecordingPredictor([])
    OnboardPredictor(rec, 60.0, base_seed=1000).warm()
    assert [c[1:] for c in rec.calls] == [(60.0, 0)]
    window = cycles.observed(short_cycle(400)).window(0, 240)
    cold = OnboardPredictor.from_config(60.0)
    warm = OnboardPredictor.from_config(60.0)
    warm.warm()
    a, b = cold.forecast(window, 3).prediction, warm.forecast(window, 3).prediction
    assert np.array_equal(a.cycle.speed, b.cycle.speed)
    assert np.array_equal(a.cycle.slope, b.cycle.slope)
    assert (a.valid, a.tries) == (b.valid, b.tries)


def test_node_warm_ups_compile_no_kernel_beyond_warmup(monkeypatch):
    """``make`` fills numba's cache with ``warmup.warm()``; the ecms and plant nodes' warm-ups
    must then only load kernels, not compile new specialisations (a deep copy's writable
    arrays, say, against the pack's read-only ones: ~18 s of compiling at a node's start-up)."""
    monkeypatch.setenv("HEV_ECMS_KERNELS", "numba")
    from hev_ecms_ros.core.ems import _jit
    from hev_ecms_ros.core.ems.warmup import warm

    warm()

    def signatures() -> dict[str, int]:
        return {n: len(f.signatures) for n, f in _jit.dispatchers().items()}

    before = signatures()
    EmsSequencer.from_config(900.0, 1.0, True, 100000, "predictive").warm()
    EmsSequencer.from_config(900.0, 1.0, True, 100000, "lookahead").warm()
    OnboardPlant.from_config(1.0).warm()
    grown = {n: k for n, k in signatures().items() if k != before.get(n, 0)}
    assert grown == {}


# --- ecms step --------------------------------------------------------------------------------
def _sequencer(h: float = 2.0) -> tuple[EmsSequencer, Any, Any]:
    pt = FakePowertrain()
    p = load_ecms_params()
    p = replace(p, feedback=replace(p.feedback, kinetic_recovery=0.0))  # the fake has no mass
    ems = OnboardEms(pt, p, 0.7, 1.0)
    return EmsSequencer(ems, UpdateSchedule(h, 1.0, min_steps=1)), pt, p


def _pred(start: float, n: int = 120) -> cycles.DriveCycle:
    c = short_cycle(400).window(100, 100 + n)
    return cycles.DriveCycle("p", start + np.arange(float(n)), c.speed, c.slope)


def test_ems_sequencer_splits_in_order_whatever_the_arrival_order():
    road = cycles.observed(short_cycle(400))
    ks = [200, 201, 202]
    dem = [(float(road.speed[k]), float(road.accel[k]), float(road.slope[k])) for k in ks]
    socs = [0.69, 0.68, 0.67]  # what a plant reports after samples 0, 1, 2
    preds = [_pred(0.0), _pred(2.0)]
    # reference: the pieces called directly in the order of the rule (predictive: β̂ without γ,
    # β per sample = β̂ + kp (x_1 − SoC before the sample))
    _, pt, p = _sequencer()
    pp, fb = p.predictive, p.feedback
    b0 = beta_from_prediction(
        pt, preds[0], 0.7, 0.7, 0.0, p.ecms.beta_initial, valid=True,
        invalid_policy=pp.invalid_prediction, target=pp.beta_hat_target, params=p.ecms,
    ).beta  # fmt: skip
    b1 = beta_from_prediction(
        pt, preds[1], socs[1], 0.7, 0.0, b0, valid=False,
        invalid_policy=pp.invalid_prediction, target=pp.beta_hat_target, params=p.ecms,
    ).beta  # fmt: skip
    lim = p.ecms.beta_limits
    betas = [
        feedback_beta(b0, 0.7, dem[0][0], 0.7, fb.kp, 0.0, *lim),
        feedback_beta(b0, socs[0], dem[1][0], 0.7, fb.kp, 0.0, *lim),
        feedback_beta(b1, socs[1], dem[2][0], 0.7, fb.kp, 0.0, *lim),
    ]
    n_c, cost = p.ecms.n_candidates, p.ecms.cost
    expect = [
        ecms_step(pt, pt.demand(*dem[0]), 0.7, betas[0], n_c, 1.0, cost),
        ecms_step(pt, pt.demand(*dem[1]), socs[0], betas[1], n_c, 1.0, cost),
        ecms_step(pt, pt.demand(*dem[2]), socs[1], betas[2], n_c, 1.0, cost),
    ]

    def feed(order: list[tuple[str, int]], warm: bool = False) -> list[Any]:
        seq, _, _ = _sequencer()
        if warm:
            seq.warm()  # a split and an update on a copy: nothing of the step changes
        out: list[Any] = []
        for what, i in order:
            ns = T0 + i * S
            if what == "d":
                out += seq.add_demand(ns, ns * 1e-9, *dem[i])
            elif what == "p":
                out += seq.add_prediction(preds[i], i == 0, 5 + i)
            else:
                out += seq.add_soc(ns, ns * 1e-9, socs[i])
        return out

    first = feed([("d", 0), ("d", 1), ("d", 2), ("s", 0), ("s", 1), ("p", 1), ("p", 0)])
    second = feed([("p", 0), ("d", 0), ("s", 0), ("d", 1), ("p", 1), ("s", 1), ("d", 2)])
    warmed = feed([("p", 0), ("d", 0), ("s", 0), ("d", 1), ("p", 1), ("s", 1), ("d", 2)], True)
    assert [(type(e), getattr(e, "split", None)) for e in warmed] == [
        (type(e), getattr(e, "split", None)) for e in second
    ]
    for out in (first, second, warmed):
        assert _kinds(out) == ["BetaUpdated", "Split", "Split", "BetaUpdated", "Split"]
        ups = [e for e in out if isinstance(e, BetaUpdated)]
        assert [(u.update, u.soc, u.valid, u.tries) for u in ups] == [
            (0, 0.7, True, 5),
            (1, socs[1], False, 6),
        ]
        assert [u.result.beta for u in ups] == [b0, b1]
        splits = [e for e in out if isinstance(e, Split)]
        assert [e.beta for e in splits] == betas
        for e, r in zip(splits, expect, strict=True):
            assert e.split.motor_torque == float(r.motor_torque)
            assert e.split.engine_torque == float(r.engine_torque)
        assert [e.split.stamp_ns for e in splits] == [T0, T0 + S, T0 + 2 * S]


def test_ems_sequencer_live_splits_an_update_sample_at_once_and_applies_beta_hat_next():
    """Live (``wait_for_prediction`` False): the update sample is split with the previous β̂,
    the prediction's β̂ is the waiting sequencer's (same SoC) and applies from the next split."""
    road = cycles.observed(short_cycle(400))
    dem = [(float(road.speed[k]), float(road.accel[k]), float(road.slope[k])) for k in (200, 201)]
    _, pt, p = _sequencer()
    pp, fb, lim = p.predictive, p.feedback, p.ecms.beta_limits
    b0 = beta_from_prediction(
        pt, _pred(0.0), 0.7, 0.7, 0.0, p.ecms.beta_initial, valid=True,
        invalid_policy=pp.invalid_prediction, target=pp.beta_hat_target, params=p.ecms,
    ).beta  # fmt: skip
    assert b0 != p.ecms.beta_initial  # else the test could not tell the two β̂ apart
    seq, _, _ = _sequencer()
    live = EmsSequencer(seq.ems, seq.schedule, wait_for_prediction=False)
    (first,) = live.add_demand(T0, T0 * 1e-9, *dem[0])  # no prediction yet: split at once
    assert isinstance(first, Split)
    assert first.beta == feedback_beta(p.ecms.beta_initial, 0.7, dem[0][0], 0.7, fb.kp, 0.0, *lim)
    (up,) = live.add_prediction(_pred(0.0), True, 3)
    assert isinstance(up, BetaUpdated) and up.late and (up.update, up.soc) == (0, 0.7)
    assert up.result.beta == b0
    assert live.add_soc(T0, T0 * 1e-9, 0.69) == []
    (second,) = live.add_demand(T0 + S, (T0 + S) * 1e-9, *dem[1])
    assert isinstance(second, Split)
    assert second.beta == feedback_beta(b0, 0.69, dem[1][0], 0.7, fb.kp, 0.0, *lim)
    (stale,) = live.add_prediction(_pred(0.0), True, 3)  # the same update again: not used
    assert isinstance(stale, Rejected) and "came after update 0" in stale.reason
    assert live.predictions == {}
    # the waiting sequencer (the default) holds the update sample until the prediction
    waiting = EmsSequencer(seq.ems.__class__(pt, p, 0.7, 1.0), seq.schedule)
    assert waiting.add_demand(T0, T0 * 1e-9, *dem[0]) == []


def test_ems_sequencer_rejects_bad_inputs():
    seq, _, _ = _sequencer()
    (r,) = seq.add_prediction(_pred(1.0), True, 1)  # starts at 1 s: no update (every 2 s)
    assert isinstance(r, Rejected) and "not at an update" in r.reason
    (r,) = seq.add_soc(T0, 1.7e9, 1.5)
    assert isinstance(r, Rejected) and "outside [0, 1]" in r.reason
    assert seq.predictions == {} and seq.soc_after == {}
    small = EmsSequencer(seq.ems, seq.schedule, max_buffered=1)
    assert small.add_demand(T0, 1.7e9, 1.0, 0.0, 0.0) == []  # waits for prediction 0
    (r,) = small.add_demand(T0 + S, 1.7e9 + 1, 1.0, 0.0, 0.0)
    assert isinstance(r, Rejected) and "1 samples buffered" in r.reason
    # not predictive: predictions are ignored and β stays the initial one
    fixed = EmsSequencer(seq.ems, seq.schedule, predictive=False)
    assert fixed.add_prediction(_pred(0.0), True, 1) == []
    assert _kinds(fixed.add_demand(T0, 1.7e9, 1.0, 0.0, 0.0)) == ["Split"]


@pytest.mark.parametrize("live", [False, True])
def test_a_demand_the_ecms_step_drops_still_counts_in_its_history(live: bool):
    """The ecms step keeps the history the history node holds (to know whether an update has a
    window, so a prediction): a demand it drops (here: its buffer of 1 is full) is held there
    all the same, so at the update whose window that sample completes the two steps agree.
    H = 3 s, window 6 samples, prior 3: update 1 (sample 3) needs samples 0, 1 and 2. Before,
    the ecms step counted 3 + 2 samples, kept β̂ ("not enough history") while the history step
    published window 1, and (live) refused its prediction as late."""
    schedule = UpdateSchedule(3.0, 1.0, min_steps=1)
    hist = GnssHistory(schedule, 2.0, _prior(3))
    seq, _, _ = _sequencer(3.0)
    ems = EmsSequencer(
        seq.ems,
        schedule,
        max_buffered=1,
        wait_for_prediction=not live,
        history=OnboardHistory(schedule, 2.0, _prior(3)),
    )
    demands: list[DemandSample] = []
    windows: list[int] = []
    for k in range(4):
        hist.add_fix(T0 + k * S, 50.0, 0)
        for e in hist.add_velocity(T0 + k * S, (3.0, 4.0, 0.0)):
            if isinstance(e, Window):
                windows.append(e.update)
            elif isinstance(e, DemandSample):
                demands.append(e)
    assert windows == [1] and [d.k for d in demands] == [0, 1, 2, 3]

    def demand(d: DemandSample) -> list[Any]:
        ns = T0 + d.k * S
        return ems.add_demand(ns, d.time_s, d.speed, d.accel, d.slope, d.distance, d.quality)

    out = demand(demands[0])  # update 0: no window (3 < 6), β̂ kept, split
    assert _kinds(out) == ["BetaUpdated", "Split"]
    assert out[0].result.reason == "not enough history: previous beta_hat kept"
    assert demand(demands[1]) == []  # waits for the SoC after sample 0
    (dropped,) = demand(demands[2])
    assert isinstance(dropped, Rejected) and "1 samples buffered" in dropped.reason
    assert _kinds(ems.add_soc(T0, T0 * 1e-9, 0.69)) == ["Split"]  # sample 1
    assert ems.add_soc(T0 + S, (T0 + S) * 1e-9, 0.68) == []
    assert ems.history is not None and ems.history.ready()  # 3 + samples 0, 1, 2
    out = demand(demands[3])  # update 1: the history node published its window
    if live:
        assert _kinds(out) == ["Split"]  # at once, with the previous β̂
        (up,) = ems.add_prediction(_pred(3.0), True, 1)
        assert isinstance(up, BetaUpdated) and up.late
    else:
        assert out == []  # waits for the prediction of window 1
        up, split = ems.add_prediction(_pred(3.0), True, 1)
        assert isinstance(up, BetaUpdated) and isinstance(split, Split)
    assert (up.update, up.soc) == (1, 0.68) and up.result.used_prediction


@pytest.mark.parametrize(("replan_s", "replan_final_s"), [(0.0, 0.0), (60.0, 0.0), (0.0, 60.0)])
def test_ems_sequencer_with_a_route_preview_equals_the_offline_lookahead_run(
    replan_s: float, replan_final_s: float
):
    """The ecms node's step for ``lookahead``: fed the samples of 1200 s of scenario 1 on the
    pass route (H = 300 s) with their travelled distance, the offline run's predictions and
    the SoC it reached, it splits nothing before the route preview came, then chooses the
    offline run's β and motor torque of every sample bit for bit, without re-plans, with one
    every 60 s (``lookahead.replan_s``: 4 per update, from the plant's SoC) and with one every
    60 s only within updates whose plan reaches the route's end (``lookahead.replan_final_s``,
    on a route that ends where the window's 1000th second is: the plan from 900 s reaches
    it). (aecms differs on that window, and the re-plans from the run without: the check can
    fail.)"""
    from hev_ecms_ros.core.scenario import scenario_cycle
    from hev_ecms_ros.core.scenario.run import run_scenario

    c = scenario_cycle(1, road="pass").window(0, 1200)
    assert np.ptp(c.altitude) > 100.0  # hilly: the plan's slope matters
    pt = Powertrain()
    base = load_ecms_params()
    la = replace(base.lookahead, replan_s=replan_s, replan_final_s=replan_final_s)
    p = replace(base, lookahead=la)
    road = RoutePreview.from_cycle(c.window(0, 1000) if replan_final_s else c)
    off = run_scenario(
        c, pt, "lookahead", horizon_s=300.0, params=p, per_sample=True, keep_predictions=True,
        preview=road,
    )  # fmt: skip
    aecms = run_scenario(c, pt, "aecms", horizon_s=300.0, per_sample=True)
    assert np.max(np.abs(off.beta - aecms.beta)) > 0.1
    if replan_s or replan_final_s:
        once = replace(base, lookahead=replace(base.lookahead, replan_s=0.0, replan_final_s=0.0))
        plain = run_scenario(
            c, pt, "lookahead", horizon_s=300.0, params=once, per_sample=True, preview=road
        )
        assert np.max(np.abs(off.beta - plain.beta)) > 0.01
    from hev_ecms_ros.core.scenario import load_scenario_config

    ems = OnboardEms(pt, p, load_scenario_config().initial_soc, 1.0, "lookahead")
    seq = EmsSequencer(ems, UpdateSchedule(300.0, 1.0, p.predictive.base_seed, min_steps=1))
    distance = cycles.travelled_distance(c.speed, c.dt)
    betas: list[float] = []
    torques: list[float] = []

    def take(events: list[Any]) -> None:
        for e in events:
            assert isinstance(e, BetaUpdated | Split), e
            if isinstance(e, Split):
                betas.append(e.beta)
                torques.append(e.split.motor_torque)

    for k in range(c.n_samples):
        ns = T0 + k * S
        if k % 300 == 0:
            entry = off.beta_log[k // 300]
            assert entry.prediction is not None
            take(seq.add_prediction(entry.prediction, entry.valid, 1))
        d = (float(c.speed[k]), float(c.accel[k]), float(c.slope[k]), float(distance[k]))
        take(seq.add_demand(ns, ns * 1e-9, *d))
        if k == 2:
            assert betas == []  # no preview yet: every sample waits
            take(seq.add_preview(road))
            assert len(betas) == 3  # samples 0-2 split (the SoCs after 0 and 1 are in)
        take(seq.add_soc(ns, ns * 1e-9, float(off.soc[k])))
    assert len(betas) == c.n_samples
    np.testing.assert_array_equal(betas, off.beta)
    np.testing.assert_array_equal(torques, off.motor_torque)
    # a demand without its distance cannot be placed on the preview
    (r,) = seq.add_demand(T0 + 5000 * S, 1.7e9, 1.0, 0.0, 0.0)
    assert isinstance(r, Rejected) and "no distance travelled" in r.reason
    (r,) = seq.add_preview(RoutePreview("other", [0.0, 10.0], [0.0, 1.0]))
    assert isinstance(r, Rejected) and "the first kept" in r.reason


@pytest.mark.parametrize("strategy", ["predictive", "lookahead"])
def test_ems_sequencer_past_the_prior_keeps_beta_hat_as_the_offline_run(strategy: str):
    """H = 1800 s: the prior (the database cycle's 1801 s) cannot fill the 3600 s window of
    update 0, so the history node publishes none and no prediction comes. The ecms node's step
    (from the config files, as the node builds it) keeps β̂ at update 0 and says why, then at
    update 1 (1801 + 1800 samples held) waits for and uses the prediction: β and the motor
    torque of every sample are the offline run's, bit for bit, and the history node's step
    agrees on which updates have a window."""
    from hev_ecms_ros.core.scenario import scenario_cycle
    from hev_ecms_ros.core.scenario.run import run_scenario

    h = 1800.0
    c = scenario_cycle(1, road="pass").window(0, 1900)
    pt = Powertrain()
    off = run_scenario(c, pt, strategy, horizon_s=h, per_sample=True, keep_predictions=True)
    assert [e.time for e in off.beta_log] == [0.0, 1800.0]
    assert "not enough history" in off.beta_log[0].reason and off.beta_log[1].valid
    seq = EmsSequencer.from_config(h, 1.0, strategy=strategy)
    hist = GnssHistory.from_config(h, 1.0)
    assert not hist.history.ready()  # update 0: no window
    if strategy == "lookahead":
        assert seq.add_preview(RoutePreview.from_cycle(c)) == []
    distance = cycles.travelled_distance(c.speed, c.dt)
    betas: list[float] = []
    torques: list[float] = []
    updates: list[BetaUpdated] = []
    for k in range(c.n_samples):
        ns = T0 + k * S
        if k == 1800:
            assert hist.history.ready()  # update 1: a window, its prediction comes
            entry = off.beta_log[1]
            assert entry.prediction is not None
            assert seq.add_prediction(entry.prediction, entry.valid, 1) == []
        hist.history.append(k, float(c.speed[k]), float(c.accel[k]), float(c.slope[k]))
        d = (float(c.speed[k]), float(c.accel[k]), float(c.slope[k]), float(distance[k]))
        for e in seq.add_demand(ns, ns * 1e-9, *d) + seq.add_soc(ns, ns * 1e-9, float(off.soc[k])):
            assert isinstance(e, BetaUpdated | Split), e
            if isinstance(e, Split):
                betas.append(e.beta)
                torques.append(e.split.motor_torque)
            else:
                updates.append(e)
    assert [u.update for u in updates] == [0, 1]
    assert not updates[0].result.used_prediction and np.isnan(updates[0].result.beta_hat)
    assert updates[0].result.reason == off.beta_log[0].reason
    assert updates[1].result.beta_hat == off.beta_log[1].beta_hat
    assert len(betas) == c.n_samples
    np.testing.assert_array_equal(betas, off.beta)
    np.testing.assert_array_equal(torques, off.motor_torque)


# --- plant step -------------------------------------------------------------------------------
def test_onboard_plant_equals_the_plant_in_any_arrival_order():
    pt = Powertrain()
    road = cycles.observed(short_cycle(400))
    ks = range(150, 160)
    inputs = []
    for i, k in enumerate(ks):
        d = pt.demand(road.speed[k], road.accel[k], road.slope[k])
        lo, hi = pt.motor_torque_limits(d.shaft_speed)
        mt = float(np.clip(0.4 * float(d.shaft_torque), lo, hi))
        inputs.append(
            (T0 + i * S, (float(road.speed[k]), float(road.accel[k]), float(road.slope[k])), mt)
        )
    plant = OnboardPlant(pt, 0.7, 1.0, 6.5)
    out: list[Any] = []
    for i, (ns, (v, a, th), mt) in enumerate(inputs):
        if i % 2:
            out += plant.add_split(ns, mt) + plant.add_demand(ns, ns * 1e-9, v, a, th)
        else:
            out += plant.add_demand(ns, ns * 1e-9, v, a, th) + plant.add_split(ns, mt)
    assert all(isinstance(e, PlantSample) for e in out) and len(out) == len(inputs)
    ref = Plant(pt, 0.7, 1.0)
    for e, (ns, (v, a, th), mt) in zip(out, inputs, strict=True):
        d = pt.demand(v, a, th)
        r = ref.step(float(d.shaft_speed), float(d.shaft_torque), mt)
        assert isinstance(e, PlantSample)
        assert (e.stamp_ns, e.soc, e.fuel_mass) == (ns, ref.soc, ref.fuel_mass)
        assert e.battery_current == float(r.battery_current)
        assert e.battery_voltage == float(r.battery_voltage) and e.capacity_ah == 6.5


def test_onboard_plant_compiled_evaluation_equals_the_numpy_reference(monkeypatch):
    """The plant step with the compiled kernels (the default) gives exactly what the numpy
    reference (``HEV_ECMS_KERNELS=numpy``: ``Plant.step``) gives: SoC, fuel, battery values,
    feasibility and violation bits, over a road with motor torques inside and beyond the motor's
    envelope (so that infeasible splits are compared too), and the same rejection."""
    from hev_ecms_ros.core.ems import kernels

    pt = Powertrain()
    road = cycles.observed(short_cycle(1200))  # a short cycle on a sloped road
    rng = np.random.default_rng(7)
    inputs = []
    for k in range(road.n_samples):
        v, a, th = float(road.speed[k]), float(road.accel[k]), float(road.slope[k])
        d = pt.demand(v, a, th)
        lo, hi = pt.motor_torque_limits(d.shaft_speed)
        mt = float(rng.uniform(1.3 * float(lo), 1.3 * float(hi))) if float(hi) > 0 else 0.0
        inputs.append((T0 + k * S, (v, a, th), mt))
    runs = {}
    for backend in ("numpy", "numba"):
        monkeypatch.setenv(kernels.ENV, backend)
        plant = OnboardPlant(pt, 0.6, 1.0, 6.5)
        assert (plant.plant.evaluate == pt.evaluate) == (backend == "numpy")  # the path chosen
        if backend == "numba":
            plant.warm()  # loads the kernel; changes nothing (compared below)
        out: list[Any] = []
        for ns, (v, a, th), mt in inputs:
            out += plant.add_demand(ns, ns * 1e-9, v, a, th) + plant.add_split(ns, mt)
        out += plant.add_demand(T0 + 10**6 * S, 0.0, -1.0, 0.0, 0.0)  # negative speed
        out += plant.add_split(T0 + 10**6 * S, 0.0)
        runs[backend] = out
    assert len(runs["numpy"]) == len(inputs) + 1
    assert any(not e.feasible for e in runs["numpy"][:-1])  # infeasible splits compared too
    assert isinstance(runs["numpy"][-1], Rejected) and "speed" in runs["numpy"][-1].reason
    assert runs["numba"] == runs["numpy"]  # frozen dataclasses: every field equal


def test_onboard_plant_drops():
    plant = OnboardPlant(Powertrain(), 0.7, 1.0, 6.5, max_unpaired=2)
    (r,) = plant.add_split(T0, math.nan)
    assert isinstance(r, Rejected) and "non-finite" in r.reason
    plant.add_demand(T0, 1.7e9, 0.0, 0.0, 0.0)  # its split never comes: dropped silently
    out = plant.add_demand(T0 + S, 1.7e9 + 1, 0.0, 0.0, 0.0) + plant.add_split(T0 + S, 0.0)
    assert _kinds(out) == ["PlantSample"]
    (r,) = plant.add_split(T0 + S, 0.0)  # already applied
    assert isinstance(r, Rejected) and "not after" in r.reason
    for i in (2, 3, 4):
        out = plant.add_demand(T0 + i * S, 1.7e9 + i, 0.0, 0.0, 0.0)
    assert _kinds(out) == ["Rejected"] and "overflow" in out[0].reason  # type: ignore[union-attr]


def test_a_skipped_demand_is_not_split_and_is_acknowledged_by_the_steps():
    """The rules of a demand the history step flagged SKIPPED live in the steps (the nodes and
    ``bag.steps.run_bag_steps`` pass the quality bits on): the ecms step answers
    :class:`Skipped` and holds nothing (the next demand is its first sample), the plant step
    answers with its unchanged state, not simulated."""
    seq, _, _ = _sequencer()
    fixed = EmsSequencer(seq.ems, seq.schedule, predictive=False)
    flags = int(Quality.SKIPPED | Quality.HELD_SPEED)
    (e,) = fixed.add_demand(T0, 1.7e9, 5.0, 0.0, 0.0, math.nan, flags)
    assert e == Skipped(T0, 1.7e9)
    assert not fixed.pending and fixed.first_ns is None and fixed.prev_ns is None
    held = int(Quality.HELD_SPEED)
    (split,) = fixed.add_demand(T0 + S, 1.7e9 + 1, 5.0, 0.0, 0.0, math.nan, held)
    assert isinstance(split, Split) and split.split.stamp_ns == T0 + S
    plant = OnboardPlant(Powertrain(), 0.7, 1.0, 6.5)
    (ack,) = plant.add_demand(T0, 1.7e9, 5.0, 0.0, 0.0, flags)
    assert isinstance(ack, PlantSample) and not ack.simulated
    assert (ack.stamp_ns, ack.soc, ack.fuel_mass, ack.fuel_rate) == (T0, 0.7, 0.0, 0.0)
    assert math.isnan(ack.battery_voltage) and math.isnan(ack.battery_current)
    out = plant.add_demand(T0 + S, 1.7e9 + 1, 5.0, 0.0, 0.0) + plant.add_split(T0 + S, 0.0)
    assert _kinds(out) == ["PlantSample"] and out[0].simulated  # type: ignore[union-attr]


def test_fallback_and_rejected_carry_their_reason():
    assert Fallback("x").reason == "x" and Rejected("y").reason == "y"
