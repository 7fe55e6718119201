"""History -> valid predicted cycle: build T, generate, smooth, validate, retry (section 2.1).

``CyclePredictor(params).predict(history, horizon_s, seed)``:

1. builds the Markov chain (:mod:`hev_ecms_ros.core.markov`) from the whole history;
2. generates candidates of ``horizon_s / dt`` samples starting from the history's last sample
   (the vehicle's state "now"), ``batch_size`` at a time, vectorised across candidates;
3. smooths speed and slope with eq. 9 (:mod:`hev_ecms_ros.core.smoothing`), clips speed at 0
   and recomputes acceleration from the smoothed speed (backward difference, as
   ``DriveCycle.accel``);
4. scores every candidate on the four criteria of :mod:`hev_ecms_ros.core.metrics` against the
   history and returns the first valid one in try order; when none of ``max_tries`` passes,
   the best (smallest worst-criterion difference) with ``valid = False``.

The predicted cycle's time starts at ``history.time[-1] + dt`` (it continues the history) and
its altitude continues from the history's last altitude.
"""

from __future__ import annotations

import importlib
import time as _time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from hev_ecms_ros.core.config import (
    check_choice,
    check_int,
    check_keys,
    check_mapping,
    check_range,
    load_yaml,
)
from hev_ecms_ros.core.cycles import DriveCycle, accel_from_speed
from hev_ecms_ros.core.markov import VELOCITY_MODES, MarkovChain
from hev_ecms_ros.core.metrics import (
    ValidityReport,
    relative_differences,
    signature_batch,
    validity_report,
)
from hev_ecms_ros.core.powertrain.vehicle import BodyParams
from hev_ecms_ros.core.smoothing import smoothing_matrix

KMH = 1.0 / 3.6


@dataclass(frozen=True)
class PredictorParams:
    """Predictor settings (SI): see config/predictor.yaml for the sources."""

    v_res: float = 8.0 * KMH  # m/s
    a_res: float = 0.2  # m/s²
    slope_res: float = float(np.deg2rad(0.5))  # rad
    velocity_mode: str = "precise"
    batch_size: int = 32
    span: int = 8  # samples
    tolerance: float = 0.15
    max_tries: int = 200
    min_history_samples: int = 120

    def __post_init__(self) -> None:
        for name in ("v_res", "a_res", "slope_res"):
            check_range("predictor", name, getattr(self, name), 0.0, lo_open=True)
        check_choice("predictor", "velocity_mode", self.velocity_mode, VELOCITY_MODES)
        check_range("predictor", "tolerance", self.tolerance, 0.0, 10.0)
        for name, lo in (
            ("batch_size", 1),
            ("span", 2),
            ("max_tries", 1),
            ("min_history_samples", 3),
        ):
            check_int("predictor", name, getattr(self, name), lo)


_SECTIONS: dict[str, set[str]] = {
    "grid": {"v_res_kmh", "a_res_mps2", "slope_res_deg"},
    "generation": {"velocity_mode", "batch_size"},
    "smoothing": {"span_samples"},
    "validity": {"tolerance", "max_tries"},
    "history": {"min_samples"},
    "study": {"lengths_s", "generations", "seed"},  # parsed by studies.parse_study_params
}


def parse_predictor_params(data: dict[str, Any]) -> PredictorParams:
    """PredictorParams from the mapping of config/predictor.yaml (strict keys and ranges)."""
    check_keys("predictor", data, set(_SECTIONS))
    for section, keys in _SECTIONS.items():
        check_keys(section, check_mapping(section, data[section]), keys)
    g, gen, sm, va, hi = (
        data[s] for s in ("grid", "generation", "smoothing", "validity", "history")
    )
    mode = check_choice("generation", "velocity_mode", gen["velocity_mode"], VELOCITY_MODES)
    return PredictorParams(
        v_res=check_range("grid", "v_res_kmh", g["v_res_kmh"], 0.0, 200.0, lo_open=True) * KMH,
        a_res=check_range("grid", "a_res_mps2", g["a_res_mps2"], 0.0, 10.0, lo_open=True),
        slope_res=float(
            np.deg2rad(
                check_range("grid", "slope_res_deg", g["slope_res_deg"], 0.0, 45.0, lo_open=True)
            )
        ),
        velocity_mode=mode,
        batch_size=check_int("generation", "batch_size", gen["batch_size"], 1),
        span=check_int("smoothing", "span_samples", sm["span_samples"], 2),
        tolerance=check_range("validity", "tolerance", va["tolerance"], 0.0, 10.0),
        max_tries=check_int("validity", "max_tries", va["max_tries"], 1),
        min_history_samples=check_int("history", "min_samples", hi["min_samples"], 3),
    )


def load_predictor_params(path: str | Path | None = None) -> PredictorParams:
    """Load config/predictor.yaml (or ``path``)."""
    return parse_predictor_params(load_yaml(path if path is not None else "predictor"))


def default_body() -> BodyParams:
    """Road-load body of the configured vehicle (config/vehicle.yaml)."""
    module = importlib.import_module("hev_ecms_ros.core.powertrain")
    load_vehicle_params = getattr(module, "load_vehicle_params", None)
    if load_vehicle_params is None:  # pragma: no cover - only while the powertrain is built
        raise ValueError(
            "no BodyParams given and hev_ecms_ros.core.powertrain.load_vehicle_params is not "
            "available; pass body= explicitly"
        )
    body = load_vehicle_params().body
    if not isinstance(body, BodyParams):
        raise ValueError("load_vehicle_params().body is not a BodyParams")
    return body


@dataclass(frozen=True)
class Prediction:
    """Result of :meth:`CyclePredictor.predict`.

    ``report`` compares ``cycle`` with the history (per-criterion relative differences, the
    failed criteria); ``tries`` is the number of candidates examined up to and including the
    returned one when valid, else ``max_tries``; ``timings`` in s: ``build``, ``generate``,
    ``smooth``, ``validate``, ``total``.
    """

    cycle: DriveCycle
    valid: bool
    report: ValidityReport
    tries: int
    seed: int
    fallbacks: int  # dead-end fallback steps used in the returned candidate
    timings: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Candidates:
    """Smoothed candidate traces (candidates, length) and their signatures (candidates, 4)."""

    speed: np.ndarray
    accel: np.ndarray
    slope: np.ndarray
    signature: np.ndarray
    fallbacks: np.ndarray


def smooth_and_score(
    chain: MarkovChain,
    body: BodyParams,
    length: int,
    candidates: int,
    *,
    seed: int | np.random.Generator | None,
    mode: str,
    span: int,
    start: int | None = None,
    timings: dict[str, float] | None = None,
    compiled_walk: bool | None = None,
) -> Candidates:
    """Generate, smooth (eq. 9) and score a batch of candidates (shared with the study)."""
    t0 = _time.perf_counter()
    gen = chain.generate(
        length,
        candidates,
        start=start,
        seed=seed,
        mode=mode,
        time_major=True,
        compiled=compiled_walk,
    )
    t1 = _time.perf_counter()
    # time-major (length, 2·candidates) block: one sparse product smooths speed and slope
    both = smoothing_matrix(length, span) @ np.concatenate([gen.speed, gen.slope], axis=1)
    speed = np.maximum(both[:, :candidates], 0.0).T
    slope = both[:, candidates:].T
    accel = np.zeros_like(speed)
    accel[:, 1:] = np.diff(speed, axis=1) / chain.dt
    t2 = _time.perf_counter()
    sig = signature_batch(body, speed, accel, slope, chain.dt)
    t3 = _time.perf_counter()
    if timings is not None:
        timings["generate"] = timings.get("generate", 0.0) + (t1 - t0)
        timings["smooth"] = timings.get("smooth", 0.0) + (t2 - t1)
        timings["validate"] = timings.get("validate", 0.0) + (t3 - t2)
    return Candidates(speed, accel, slope, sig, gen.fallbacks)


class PredictorLike(Protocol):
    """What the onboard step needs from a predictor (:class:`CyclePredictor` or a test double)."""

    def predict(self, history: DriveCycle, horizon_s: float, seed: int, /) -> Prediction: ...


class CyclePredictor:
    """Predicts the next ``horizon_s`` of driving from a history (paper section 2.1)."""

    def __init__(
        self,
        params: PredictorParams | None = None,
        body: BodyParams | None = None,
        compiled_walk: bool | None = None,
    ):
        """``compiled_walk``: the Markov walk compiled or numpy's (the same draws, so the same
        predictions); None follows the kernels' switch (``core.ems.kernels.backend``)."""
        self.params = params if params is not None else load_predictor_params()
        self.body = body if body is not None else default_body()
        self.compiled_walk = compiled_walk

    def check_history(self, history: DriveCycle, horizon_s: float) -> int:
        """Validate the inputs; return the horizon in samples."""
        if not isinstance(history, DriveCycle):
            raise ValueError(f"history must be a DriveCycle, got {type(history).__name__}")
        n = history.n_samples
        if n < self.params.min_history_samples:
            raise ValueError(
                f"history too short: {n} samples, need at least "
                f"{self.params.min_history_samples} (history.min_samples)"
            )
        for name in ("speed", "slope", "altitude", "time"):
            if not np.all(np.isfinite(getattr(history, name))):
                raise ValueError(f"history.{name}: contains NaN or infinite values")
        try:
            h = float(horizon_s)
        except (TypeError, ValueError):
            raise ValueError(f"horizon_s must be a number, got {horizon_s!r}") from None
        if not (np.isfinite(h) and h > 0):
            raise ValueError(f"horizon_s must be positive and finite, got {horizon_s!r}")
        dt = history.dt
        steps = h / dt
        if abs(steps - round(steps)) > 1e-6 or round(steps) < 2:
            raise ValueError(
                f"horizon_s must be a multiple of the history's dt ({dt} s) of at least 2 "
                f"samples, got {horizon_s}"
            )
        return round(steps)

    def build_chain(self, history: DriveCycle) -> MarkovChain:
        p = self.params
        return MarkovChain(
            history.speed,
            history.accel,
            history.slope,
            p.v_res,
            p.a_res,
            p.slope_res,
            dt=history.dt,
        )

    def reference_signature(self, history: DriveCycle) -> np.ndarray:
        return signature_batch(self.body, history.speed, history.accel, history.slope, history.dt)

    def predict(self, history: DriveCycle, horizon_s: float, seed: int) -> Prediction:
        """A predicted cycle of ``horizon_s / dt`` samples following ``history``."""
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        t_start = _time.perf_counter()
        length = self.check_history(history, horizon_s)
        p = self.params
        chain = self.build_chain(history)
        ref = self.reference_signature(history)
        timings: dict[str, float] = {"build": _time.perf_counter() - t_start}

        best: tuple[float, int, Candidates, int] | None = None  # (score, try, batch, column)
        chosen: tuple[int, Candidates, int] | None = None
        tried = 0
        batch_no = 0
        while tried < p.max_tries:
            size = min(p.batch_size, p.max_tries - tried)
            rng = np.random.default_rng(np.random.SeedSequence([int(seed), batch_no]))
            cand = smooth_and_score(
                chain,
                self.body,
                length,
                size,
                seed=rng,
                mode=p.velocity_mode,
                span=p.span,
                timings=timings,
                compiled_walk=self.compiled_walk,
            )
            t0 = _time.perf_counter()
            rel = np.abs(relative_differences(cand.signature, ref[None, :]))
            worst = rel.max(axis=1)
            ok = np.flatnonzero(worst <= p.tolerance)
            timings["validate"] = timings.get("validate", 0.0) + (_time.perf_counter() - t0)
            if ok.size:
                c = int(ok[0])
                chosen = (tried + c + 1, cand, c)
                break
            c = int(np.argmin(worst))
            if best is None or worst[c] < best[0]:
                best = (float(worst[c]), tried + c + 1, cand, c)
            tried += size
            batch_no += 1

        if chosen is not None:
            tries, cand, c = chosen
        else:
            assert best is not None
            _, _, cand, c = best
            tries = p.max_tries
        dt = history.dt
        speed = cand.speed[c].copy()
        slope = cand.slope[c].copy()
        time = history.time[-1] + dt * np.arange(1, length + 1, dtype=np.float64)
        altitude = history.altitude[-1] + np.cumsum(speed * dt * np.sin(slope))
        cycle = DriveCycle(f"{history.name}:prediction", time, speed, slope, altitude)
        sig = signature_batch(self.body, speed, accel_from_speed(speed, dt), slope, dt)
        report = validity_report(sig, ref, p.tolerance)
        timings["total"] = _time.perf_counter() - t_start
        return Prediction(
            cycle=cycle,
            valid=report.valid,
            report=report,
            tries=tries,
            seed=int(seed),
            fallbacks=int(cand.fallbacks[c]),
            timings=timings,
        )
