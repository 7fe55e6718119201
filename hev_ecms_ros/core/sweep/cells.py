"""The cells of a sweep: one run of the core each, keyed by a stable hash of its inputs.

A cell is one run of ``core.evaluate``: a reference (``ecms-opt`` or ``dp``, one per cycle ×
road × vehicle: every strategy cell of that group is joined to them, never recomputed) or one
seed of one strategy at one horizon (``evaluate.strategy_run``). :func:`run_cell` is what a
Dask worker executes; it never raises: an error comes back as a failed record with its
traceback, so one bad cell does not stop the sweep.

The key (:func:`cell_key`) hashes what determines the result: the case (scenario number or
standard name and road, or a file's label and content; the content of the spec's route file),
the vehicle overrides, the strategy,
the horizon, the seed index and the content of every configuration file (:func:`config_digest`).
Seeds travel with the cell (``evaluate``: base seed + k·SEED_STRIDE), never through a global
random state, so a cell gives the same record on any worker. A worker checks that its
configuration is the sweep's (a worker of a real cluster may have another installation).
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import time
import traceback
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from hev_ecms_ros.core.cycle_predictor import CyclePredictor
    from hev_ecms_ros.core.ems.params import EnergyManagementParams
    from hev_ecms_ros.core.evaluate import EvalCycle, RunFigures
    from hev_ecms_ros.core.powertrain import Powertrain

FORMAT = 1  # of the keys and records; a change of meaning bumps it (old cells then re-run)


def _tree_digest(root: Path, h: Any) -> None:
    files = sorted(p for p in root.rglob("*") if p.is_file() and not p.name.startswith("."))
    for p in files:
        h.update(p.relative_to(root).as_posix().encode() + b"\0")
        h.update(p.read_bytes() + b"\0")


def config_digest(directory: Path | None = None) -> str:
    """sha256 of every file of the configuration directory (``core.config.config_dir``)."""
    from hev_ecms_ros.core.config import config_dir

    h = hashlib.sha256()
    _tree_digest(directory or config_dir(), h)
    return h.hexdigest()


def file_digest(path: Path) -> str:
    """sha256 of a cycle file (a bag directory: of every file in it)."""
    h = hashlib.sha256()
    if path.is_dir():
        _tree_digest(path, h)
    else:
        h.update(path.read_bytes())
    return h.hexdigest()


@dataclass(frozen=True)
class Cell:
    """One run of a sweep (what a worker is sent, with the case and the config digest)."""

    order: int  # position in the spec's product: the table's row order
    case: str  # the case's label (cycle on its road)
    vehicle: int  # index of the vehicle variant in the spec
    overrides: str  # the variant's canonical JSON (spec.VehicleVariant.canonical)
    strategy: str
    horizon_s: float | None  # None: a reference or a strategy that does not use H
    seed_index: int | None  # None: a reference
    key: str

    @property
    def reference(self) -> bool:
        return self.seed_index is None

    @property
    def group(self) -> tuple[str, int, str, float | None]:
        """The cells that differ only in the seed (run further seeds if one is stochastic)."""
        return (self.case, self.vehicle, self.strategy, self.horizon_s)


def cell_key(
    config_sha: str,
    case_identity: dict[str, Any],
    overrides: str,
    strategy: str,
    horizon_s: float | None,
    seed_index: int | None,
) -> str:
    """A stable hash of a cell's inputs (module docstring)."""
    payload = {
        "format": FORMAT,
        "config": config_sha,
        "case": case_identity,
        "vehicle": json.loads(overrides),
        "strategy": strategy,
        "horizon_s": horizon_s,
        "seed_index": seed_index,
    }
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:24]


# --- on the worker ------------------------------------------------------------------------
@functools.lru_cache(maxsize=8)
def _powertrain(config_sha: str, overrides: str) -> Powertrain:
    from hev_ecms_ros.core.powertrain import Powertrain
    from hev_ecms_ros.core.powertrain.params import parse_vehicle_params
    from hev_ecms_ros.core.sweep.spec import VehicleVariant, vehicle_data

    variant = VehicleVariant(tuple(sorted(json.loads(overrides).items())))
    return Powertrain(parse_vehicle_params(vehicle_data(variant)))


@functools.lru_cache(maxsize=2)
def _ecms_params(config_sha: str) -> EnergyManagementParams:
    from hev_ecms_ros.core.ems.params import load_ecms_params

    return load_ecms_params()


@functools.lru_cache(maxsize=8)
def _predictor(config_sha: str, overrides: str) -> CyclePredictor:
    """The Markov predictor with the variant's road-load body (what its onboard unit knows)."""
    from hev_ecms_ros.core.cycle_predictor import CyclePredictor

    return CyclePredictor(body=_powertrain(config_sha, overrides).params.body)


def warm(config_sha: str, overrides: str = "{}") -> int:
    """Import the core and fill this process's caches (benchmarks time warm workers)."""
    _ecms_params(config_sha)
    _predictor(config_sha, overrides)
    return os.getpid()


def run_cell(cell: Cell, case: EvalCycle, config_sha: str) -> dict[str, Any]:
    """Run ``cell`` on ``case``; the record (``status`` ok with the run's figures, or failed
    with the error and its traceback). Never raises."""
    from hev_ecms_ros.core import evaluate as ev

    t0 = time.perf_counter()
    record: dict[str, Any] = {"key": cell.key, "format": FORMAT}
    try:
        here = config_digest()
        if here != config_sha:
            from hev_ecms_ros.core.config import config_dir

            raise RuntimeError(
                f"this worker's configuration ({config_dir()}, sha256 {here[:12]}) is not the "
                f"sweep's (sha256 {config_sha[:12]}): give every worker the same config "
                "(HEV_ECMS_CONFIG_DIR or the same installation)"
            )
        pt = _powertrain(config_sha, cell.overrides)
        params = _ecms_params(config_sha)
        kg: float | None = None
        if cell.seed_index is None:
            run = ev.reference_run(case, cell.strategy, pt, params)
            if cell.strategy == "ecms-opt":
                kg = ev.reference_kg_per_soc(run, pt)
        else:
            predictor = _predictor(config_sha, cell.overrides)
            run = ev.strategy_run(
                case, cell.strategy, cell.horizon_s, cell.seed_index, pt, params, predictor
            )
        updates = ev.update_rows(ev.CaseResult(case, [run], math.nan))
        record |= {
            "status": "ok",
            "figures": asdict(ev.RunFigures.of(run)),
            "kg_per_soc": kg,
            "updates": updates,
        }
    except Exception as exc:
        record |= {
            "status": "failed",
            "error": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc(),
        }
    record["cell_time_s"] = time.perf_counter() - t0
    return record


def failed_record(key: str, error: str, tb: str = "", cell_time_s: float = 0.0) -> dict[str, Any]:
    """The record of a cell that could not run (its case did not load, its worker died)."""
    return {
        "key": key,
        "format": FORMAT,
        "status": "failed",
        "error": error,
        "traceback": tb,
        "cell_time_s": cell_time_s,
    }


def figures_of(record: dict[str, Any]) -> RunFigures:
    """The run's figures of an ok record (as ``run_cell`` made them, through JSON)."""
    from hev_ecms_ros.core.evaluate import RunFigures

    f = dict(record["figures"])
    f["comparable_errors_pct"] = tuple(f["comparable_errors_pct"])
    return RunFigures(**f)
