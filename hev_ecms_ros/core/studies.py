"""Compression study (paper section 2.2, Fig. 4-7): how long must a generated cycle be?

From the database (WLTC3b on a seeded random road, 1800 s) one transition table is built; for
every length L of eq. 10 and every velocity mode, ``generations`` chains of L samples start
from the database's first sample (the idle state, as in the paper: "a transition that began
from the idle state"), are smoothed with eq. 9 and compared with the *whole* database on the
four validity criteria (relative differences; Fig. 5 = speed std, Fig. 6 = max speed). A
generation is *valid* when all four are within the predictor's tolerance.

The study reuses the predictor's batch pipeline (:func:`predictor.smooth_and_score`), so what
it measures is exactly what the onboard predictor produces.
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hev_ecms_ros.core.config import check_int, check_keys, load_yaml
from hev_ecms_ros.core.cycle_predictor import PredictorParams, smooth_and_score
from hev_ecms_ros.core.cycles import DriveCycle
from hev_ecms_ros.core.markov import VELOCITY_MODES, MarkovChain
from hev_ecms_ros.core.metrics import CRITERIA, relative_differences, signature_batch
from hev_ecms_ros.core.powertrain.vehicle import BodyParams
from hev_ecms_ros.core.types import FloatArray

TYPICAL_LENGTHS: tuple[int, ...] = (900, 1440, 1800)  # Fig. 7
KMH = 1.0 / 3.6


@dataclass(frozen=True)
class StudyParams:
    """Lengths L in s (eq. 10), generations per L, seed of the generations."""

    lengths_s: tuple[int, ...] = (180, 360, 540, 720, 900, 1080, 1260, 1440, 1620, 1800, 2700)
    generations: int = 200
    seed: int = 2019


def parse_study_params(data: dict[str, Any]) -> StudyParams:
    """StudyParams from the ``study`` mapping of config/predictor.yaml."""
    check_keys("study", data, {"lengths_s", "generations", "seed"})
    lengths = data["lengths_s"]
    if not isinstance(lengths, list) or not lengths:
        raise ValueError(f"study.lengths_s: expected a non-empty list, got {lengths!r}")
    return StudyParams(
        tuple(check_int("study", f"lengths_s[{i}]", x, 2) for i, x in enumerate(lengths)),
        check_int("study", "generations", data["generations"], 1),
        check_int("study", "seed", data["seed"], 0),
    )


def load_study_params(path: str | Path | None = None) -> StudyParams:
    data = load_yaml(path if path is not None else "predictor")
    if "study" not in data or not isinstance(data["study"], dict):
        raise ValueError("predictor config: missing mapping 'study'")
    return parse_study_params(data["study"])


@dataclass(frozen=True)
class LengthSummary:
    """Statistics of the generations of one (mode, L)."""

    mode: str
    length_s: int
    median: dict[str, float]  # per criterion, signed relative difference
    q25: dict[str, float]
    q75: dict[str, float]
    within_10pct: dict[str, float]  # share of generations with |difference| <= 10 %
    valid_share: float  # all four criteria within the tolerance
    reach_100kmh_share: float  # share of generations whose max speed reaches 100 km/h
    fallback_steps: float  # mean dead-end/escape steps per generation


@dataclass(frozen=True)
class StudyResult:
    """Per-generation relative differences and summaries, plus example traces."""

    database: DriveCycle
    params: StudyParams
    tolerance: float
    modes: tuple[str, ...]
    relative: dict[tuple[str, int], FloatArray]  # (generations, 4) in CRITERIA order
    max_speed: dict[tuple[str, int], FloatArray]  # m/s per generation
    summaries: list[LengthSummary]
    typical: dict[tuple[str, int], FloatArray]  # smoothed speed of a typical generation
    example: dict[str, dict[str, FloatArray]]  # per mode: Fig. 4 traces (speed, accel, slope)
    wall_time_s: float
    timings: dict[str, float] = field(default_factory=dict)

    def summary(self, mode: str, length_s: int) -> LengthSummary:
        for s in self.summaries:
            if s.mode == mode and s.length_s == length_s:
                return s
        raise KeyError((mode, length_s))

    def rows(self) -> list[dict[str, Any]]:
        """One row per generation (for CSV)."""
        out: list[dict[str, Any]] = []
        for (mode, length), rel in self.relative.items():
            vmax = self.max_speed[(mode, length)]
            for g in range(rel.shape[0]):
                row: dict[str, Any] = {"mode": mode, "length_s": length, "generation": g}
                row.update({f"rel_{c}": round(float(rel[g, i]), 6) for i, c in enumerate(CRITERIA)})
                row["max_speed_kmh"] = round(float(vmax[g] / KMH), 3)
                row["valid"] = bool(np.all(np.abs(rel[g]) <= self.tolerance))
                out.append(row)
        return out


def _summarise(
    mode: str, length: int, rel: FloatArray, vmax: FloatArray, fb: FloatArray, tol: float
) -> LengthSummary:
    def per(fn: Callable[[FloatArray], float]) -> dict[str, float]:
        return {c: float(fn(rel[:, i])) for i, c in enumerate(CRITERIA)}

    return LengthSummary(
        mode=mode,
        length_s=length,
        median=per(lambda x: float(np.median(x))),
        q25=per(lambda x: float(np.percentile(x, 25))),
        q75=per(lambda x: float(np.percentile(x, 75))),
        within_10pct=per(lambda x: float(np.mean(np.abs(x) <= 0.10))),
        valid_share=float(np.mean(np.all(np.abs(rel) <= tol, axis=1))),
        reach_100kmh_share=float(np.mean(vmax >= 100.0 * KMH - 1e-9)),
        fallback_steps=float(np.mean(fb)),
    )


def compression_study(
    database: DriveCycle,
    body: BodyParams,
    predictor: PredictorParams,
    study: StudyParams | None = None,
    *,
    modes: Sequence[str] = VELOCITY_MODES,
    progress: Callable[[int, int, str], None] | None = None,
) -> StudyResult:
    """Run the study; ``progress(done, total, label)`` is called after every (mode, L)."""
    sp = study if study is not None else StudyParams()
    modes = tuple(modes)
    for m in modes:
        if m not in VELOCITY_MODES:
            raise ValueError(f"mode must be one of {VELOCITY_MODES}, got {m!r}")
    if not modes:
        raise ValueError("modes: need at least one velocity mode")
    t0 = _time.perf_counter()
    dt = database.dt
    chain = MarkovChain(
        database.speed,
        database.accel,
        database.slope,
        predictor.v_res,
        predictor.a_res,
        predictor.slope_res,
        dt=dt,
    )
    ref = signature_batch(body, database.speed, database.accel, database.slope, dt)
    relative: dict[tuple[str, int], FloatArray] = {}
    max_speed: dict[tuple[str, int], FloatArray] = {}
    typical: dict[tuple[str, int], FloatArray] = {}
    example: dict[str, dict[str, FloatArray]] = {}
    summaries: list[LengthSummary] = []
    timings: dict[str, float] = {}
    total = len(modes) * len(sp.lengths_s)
    done = 0
    for mi, mode in enumerate(modes):
        for length in sp.lengths_s:
            steps = round(length / dt)
            rng = np.random.default_rng(np.random.SeedSequence([sp.seed, mi, length]))
            cand = smooth_and_score(
                chain,
                body,
                steps,
                sp.generations,
                seed=rng,
                mode=mode,
                span=predictor.span,
                start=0,
                timings=timings,
            )
            rel = relative_differences(cand.signature, ref[None, :])
            vmax = cand.signature[:, 2]
            relative[(mode, length)] = rel
            max_speed[(mode, length)] = vmax
            fb = cand.fallbacks.astype(np.float64)
            summaries.append(_summarise(mode, length, rel, vmax, fb, predictor.tolerance))
            if length in TYPICAL_LENGTHS:
                std_rel = rel[:, 3]
                g = int(np.argmin(np.abs(std_rel - np.median(std_rel))))
                typical[(mode, length)] = cand.speed[g].copy()
            if mode not in example and steps >= database.n_samples - 1:
                ok = np.flatnonzero(np.all(np.abs(rel) <= predictor.tolerance, axis=1))
                g = int(ok[0]) if ok.size else int(np.argmin(np.abs(rel).max(axis=1)))
                example[mode] = {
                    "speed": cand.speed[g].copy(),
                    "accel": cand.accel[g].copy(),
                    "slope": cand.slope[g].copy(),
                }
            done += 1
            if progress is not None:
                progress(done, total, f"{mode} L={length}s")
    return StudyResult(
        database=database,
        params=sp,
        tolerance=predictor.tolerance,
        modes=modes,
        relative=relative,
        max_speed=max_speed,
        summaries=summaries,
        typical=typical,
        example=example,
        wall_time_s=_time.perf_counter() - t0,
        timings=timings,
    )
