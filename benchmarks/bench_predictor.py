"""Predictor speed: T build, one candidate, full predict, compression study, vs naive.

The naive reference is a plain per-sample Python implementation of the same algorithm (dict of
successor lists, one ``random.random()`` per step, a per-point tricube weighted line, scalar
loops for the criteria), built here so that the ratio is measured in the same run on the same
machine. Figures are printed, never asserted.
"""

from __future__ import annotations

import dataclasses
import math
import random
import statistics
import time
from collections.abc import Callable

import numpy as np

from hev_ecms_ros.core.cycle_predictor import (
    CyclePredictor,
    load_predictor_params,
    smooth_and_score,
)
from hev_ecms_ros.core.cycles import DriveCycle
from hev_ecms_ros.core.markov import MarkovChain
from hev_ecms_ros.core.powertrain import load_vehicle_params
from hev_ecms_ros.core.powertrain.vehicle import BodyParams
from hev_ecms_ros.core.scenario import database_cycle
from hev_ecms_ros.core.studies import compression_study, load_study_params


def _timeit(fn: Callable[[], object], repeat: int) -> list[float]:
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


# --- naive per-sample reference --------------------------------------------------------------
class NaivePredictor:
    def __init__(
        self,
        body: BodyParams,
        v_res: float,
        a_res: float,
        th_res: float,
        span: int,
        escape_state: tuple[int, int, int] | None,
    ) -> None:
        self.body, self.res, self.span = body, (th_res, a_res, v_res), span
        # (k, m, n) whose successors follow the history's last sample (the end-of-history trap
        # escape of markov.py; taken from MarkovChain: this class is a speed reference only)
        self.escape_state = escape_state

    def _state(self, v: float, a: float, th: float, lo: tuple[float, float]) -> tuple[int, ...]:
        th_res, a_res, v_res = self.res
        return (
            math.floor((th - lo[0]) / th_res + 1e-9),
            math.floor((a - lo[1]) / a_res + 1e-9),
            math.floor(v / v_res + 1e-9),
        )

    def build(self, v: list[float], a: list[float], th: list[float]) -> dict:
        lo = (
            math.floor(min(th) / self.res[0] + 1e-9) * self.res[0],
            math.floor(min(a) / self.res[1] + 1e-9) * self.res[1],
        )
        states = [self._state(v[i], a[i], th[i], lo) for i in range(len(v))]
        table: dict[tuple[int, ...], list[int]] = {}
        for i in range(len(v) - 1):
            table.setdefault(states[i], []).append(i + 1)
        return {"table": table, "states": states}

    def generate(self, model: dict, start: int, length: int, rnd: random.Random) -> list[int]:
        table, states = model["table"], model["states"]
        cur, out, last = start, [], len(states) - 1
        for _ in range(length):
            if cur == last and self.escape_state is not None:
                succ = table.get(self.escape_state) or table[states[cur]]
            else:
                succ = table[states[cur]]
            cur = succ[int(rnd.random() * len(succ))]
            out.append(cur)
        return out

    def smooth(self, y: list[float]) -> list[float]:
        n, span, out = len(y), min(self.span, len(y)), []
        left = 0
        for i in range(n):
            while left + span < n and i > (2 * left + span) / 2:
                left += 1
            xs = range(left, left + span)
            r = max(abs(x - i) for x in xs)
            w = [(1 - (abs(x - i) / r) ** 3) ** 3 for x in xs]
            sw = sum(w)
            xm = sum(wk * x for wk, x in zip(w, xs, strict=True)) / sw
            ym = sum(wk * y[x] for wk, x in zip(w, xs, strict=True)) / sw
            sxx = sum(wk * (x - xm) ** 2 for wk, x in zip(w, xs, strict=True))
            sxy = sum(wk * (x - xm) * (y[x] - ym) for wk, x in zip(w, xs, strict=True))
            out.append(ym + (sxy / sxx) * (i - xm) if sxx > 0 else ym)
        return out

    def signature(self, v: list[float], th: list[float], dt: float) -> tuple[float, ...]:
        b = self.body
        work = dist = 0.0
        for k in range(len(v)):
            a = 0.0 if k == 0 else (v[k] - v[k - 1]) / dt
            f = b.mass * a + b.mass * b.gravity * math.sin(th[k])
            f += 0.5 * b.air_density * b.drag_coefficient * b.frontal_area * v[k] ** 2
            if v[k] > 0:
                f += b.rolling_coefficient * b.mass * b.gravity * math.cos(th[k])
            if f > 0:
                work += f * v[k] * dt
                dist += v[k] * dt
        return (work / dist if dist else 0.0, statistics.fmean(v), max(v), statistics.pstdev(v))

    def one_try(self, model: dict, hist: DriveCycle, length: int, rnd: random.Random) -> tuple:
        idx = self.generate(model, hist.n_samples - 1, length, rnd)
        v = [max(0.0, x) for x in self.smooth([float(hist.speed[i]) for i in idx])]
        th = self.smooth([float(hist.slope[i]) for i in idx])
        return self.signature(v, th, hist.dt)

    def predict(self, hist: DriveCycle, length: int, seed: int, tol: float, max_tries: int) -> int:
        v, a, th = (list(map(float, x)) for x in (hist.speed, hist.accel, hist.slope))
        model = self.build(v, a, th)
        ref = self.signature(v, th, hist.dt)
        rnd = random.Random(seed)
        for t in range(1, max_tries + 1):
            sig = self.one_try(model, hist, length, rnd)
            if all(abs(s / r - 1) <= tol for s, r in zip(sig, ref, strict=True)):
                return t
        return max_tries


def main() -> None:
    body = load_vehicle_params().body
    params = load_predictor_params()
    hist = database_cycle()
    horizon = 900
    print(f"history {hist.name}: {hist.n_samples} samples ({hist.duration:.0f} s), H {horizon} s")

    # T build
    build = _timeit(
        lambda: MarkovChain(
            hist.speed, hist.accel, hist.slope, params.v_res, params.a_res, params.slope_res
        ),
        200,
    )
    ch = MarkovChain(
        hist.speed, hist.accel, hist.slope, params.v_res, params.a_res, params.slope_res
    )
    k, m, n = ch.grid.shape
    dense = (k * m * n) ** 2 * 8
    print(
        f"T build from {hist.duration:.0f} s: median {1e3 * np.median(build):.3f} ms; grid "
        f"K×M×N = {k}×{m}×{n} = {k * m * n} states, {ch.states.size} observed, "
        f"{ch.n_transitions} transitions, T = {ch.nbytes / 1024:.1f} KiB "
        f"(a dense (K·M·N)² float64 matrix would be {dense / 2**20:.0f} MiB)"
    )

    # one candidate and a batch
    one = _timeit(
        lambda: smooth_and_score(ch, body, horizon, 1, seed=1, mode="precise", span=8), 100
    )
    bs = params.batch_size
    batch = _timeit(
        lambda: smooth_and_score(ch, body, horizon, bs, seed=1, mode="precise", span=8), 50
    )
    print(
        f"one generation + smoothing + validation of {horizon} s: {1e3 * np.median(one):.3f} ms; "
        f"batch of {bs}: {1e3 * np.median(batch):.3f} ms = {1e3 * np.median(batch) / bs:.3f} ms "
        "per candidate"
    )

    # full predict, both modes
    results: dict[str, list[float]] = {}
    for mode in ("precise", "integrated"):
        pr = CyclePredictor(dataclasses.replace(params, velocity_mode=mode), body)
        times, tries, valid = [], [], []
        for seed in range(120):
            t0 = time.perf_counter()
            p = pr.predict(hist, horizon, seed)
            times.append(time.perf_counter() - t0)
            tries.append(p.tries)
            valid.append(p.valid)
        results[mode] = times
        print(
            f"full predict ({mode}, {len(times)} seeds, {params.tolerance:.0%}): median "
            f"{1e3 * np.median(times):.2f} ms, p99 {1e3 * np.percentile(times, 99):.2f} ms, "
            f"max {1e3 * max(times):.2f} ms; tries median {np.median(tries):.0f}, "
            f"p99 {np.percentile(tries, 99):.0f}; valid {100 * np.mean(valid):.0f} %"
        )
    pr450 = CyclePredictor(params, body)
    h900 = hist.window(hist.n_samples - 900, hist.n_samples)
    t450 = [pr450.predict(h900, 450, s).timings["total"] for s in range(100)]
    tr450 = [pr450.predict(h900, 450, s).tries for s in range(100)]
    print(
        f"full predict (precise) 450 s from the last 900 s: median {1e3 * np.median(t450):.2f} ms, "
        f"p99 {1e3 * np.percentile(t450, 99):.2f} ms; tries median {np.median(tr450):.0f}"
    )

    # compression study
    sp = load_study_params()
    t0 = time.perf_counter()
    study = compression_study(hist, body, params, sp)
    wall = time.perf_counter() - t0
    print(
        f"compression study ({len(sp.lengths_s)} lengths × {sp.generations} generations × "
        f"{len(study.modes)} modes, 1 process): {wall:.2f} s"
    )

    # naive reference
    esc = None
    if ch.end_escapes:
        kk, mm, nn = ch.grid.unflat(int(ch.states[ch.escape_row]))
        esc = (int(kk), int(mm), int(nn))
    naive = NaivePredictor(body, params.v_res, params.a_res, params.slope_res, params.span, esc)
    v, a, th = (list(map(float, x)) for x in (hist.speed, hist.accel, hist.slope))
    nb = _timeit(lambda: naive.build(v, a, th), 5)
    model = naive.build(v, a, th)
    rnd = random.Random(0)
    ntry = _timeit(lambda: naive.one_try(model, hist, horizon, rnd), 10)
    npred = []
    ntries = []
    for seed in range(5):
        t0 = time.perf_counter()
        ntries.append(naive.predict(hist, horizon, seed, params.tolerance, params.max_tries))
        npred.append(time.perf_counter() - t0)
    ours_try = np.median(batch) / bs
    print(
        f"naive per-sample Python reference: T build {1e3 * np.median(nb):.2f} ms "
        f"(ours ×{np.median(nb) / np.median(build):.0f} faster); one try "
        f"{1e3 * np.median(ntry):.2f} ms (ours in batch ×{np.median(ntry) / ours_try:.0f} faster "
        f"per candidate, ×{np.median(ntry) / np.median(one):.1f} for a single one); full predict "
        f"median {1e3 * np.median(npred):.0f} ms over {len(npred)} seeds (tries {ntries}); "
        f"ours ×{np.median(npred) / np.median(results['precise']):.0f} faster"
    )
