"""Compiled (numba) kernels of the energy management. Only
:mod:`hev_ecms_ros.core.ems.kernels` calls these.

Every function repeats, operation for operation, the numpy reference (``Powertrain.evaluate``,
``candidates.choose_index``, ``dp._interp``, ``dp.grid_step``): same formulas in the same order,
no fast-math and no fused multiply-add, so the floating-point results are the reference's bit
for bit (tests compare both paths).

Modules, by concern: ``base`` (njit as they compile with it), ``physics`` (one sample:
table lookups, sample constants, a candidate's powers, the battery step, evaluate),
``table`` (the static table of a demand and its compact rows), ``choice`` (eq. 24 per sample,
with pruning and the β interval of a choice), ``runs`` (fixed-β, feedback, certified and fused
runs, the node's step), ``dp`` (dynamic programming's stage and passes). The named tuples they
pass, the indices of the packed scalars and the violation bits are in
:mod:`hev_ecms_ros.core.ems.kernel_layout` (no numba there: ``kernels`` packs with it).

numba keys each function's on-disk cache by its own file, but a kernel inlines functions of
the other modules (and reads the powertrain's tolerances as constants): :func:`_tie_caches`
keys every kernel's cache by all those sources together, so that editing any of them
recompiles every kernel instead of loading one compiled against the old code.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from types import ModuleType
from typing import Any

from hev_ecms_ros.core.ems import kernel_layout as layout
from hev_ecms_ros.core.ems._jit import base, choice, dp, physics, runs, table
from hev_ecms_ros.core.ems._jit.choice import choose_row, choose_row_ir, choose_rows
from hev_ecms_ros.core.ems._jit.dp import (
    dp_backward,
    dp_band,
    dp_columns,
    dp_floor,
    dp_forward,
    stage,
    stage_power,
    unavoidable,
)
from hev_ecms_ros.core.ems._jit.physics import (
    battery_consts,
    battery_step,
    evaluate_flat,
    evaluate_rows,
    interp,
    sample_consts,
)
from hev_ecms_ros.core.ems._jit.runs import run_fused, run_stored, run_table, split_one
from hev_ecms_ros.core.ems._jit.table import static_grid, static_table
from hev_ecms_ros.core.ems.kernel_layout import (
    N_CONSTS,
    N_FIELDS,
    N_SCALARS,
    S_AUX,
    S_CAPACITY_AH,
    S_ENG_MAX_POWER,
    S_ENG_MAX_SPEED,
    S_ENG_MIN_SPEED,
    S_ETA_GB,
    S_ETA_MB,
    S_FUEL_MAP,
    S_LHV,
    S_LOSS_MAP,
    S_MAX_CHG_I,
    S_MAX_DIS_I,
    S_MOT_MAX_POWER,
    S_MOT_MAX_TORQUE,
    S_SOC_MAX,
    S_SOC_MIN,
    S_V_MAX,
    S_V_MIN,
    FeedbackGains,
    Packed,
)
from hev_ecms_ros.core.powertrain import powertrain as _powertrain

MODULES: tuple[ModuleType, ...] = (physics, table, choice, runs, dp)

__all__ = [
    "MODULES",
    "N_CONSTS",
    "N_FIELDS",
    "N_SCALARS",
    "S_AUX",
    "S_CAPACITY_AH",
    "S_ENG_MAX_POWER",
    "S_ENG_MAX_SPEED",
    "S_ENG_MIN_SPEED",
    "S_ETA_GB",
    "S_ETA_MB",
    "S_FUEL_MAP",
    "S_LHV",
    "S_LOSS_MAP",
    "S_MAX_CHG_I",
    "S_MAX_DIS_I",
    "S_MOT_MAX_POWER",
    "S_MOT_MAX_TORQUE",
    "S_SOC_MAX",
    "S_SOC_MIN",
    "S_V_MAX",
    "S_V_MIN",
    "FeedbackGains",
    "Packed",
    "battery_consts",
    "battery_step",
    "choose_row",
    "choose_row_ir",
    "choose_rows",
    "dispatchers",
    "dp_backward",
    "dp_band",
    "dp_columns",
    "dp_floor",
    "dp_forward",
    "evaluate_flat",
    "evaluate_rows",
    "interp",
    "run_fused",
    "run_stored",
    "run_table",
    "sample_consts",
    "split_one",
    "stage",
    "stage_power",
    "static_grid",
    "static_table",
    "unavoidable",
]


def dispatchers() -> dict[str, Any]:
    """Every compiled function of the kernel modules, by ``module.name``."""
    from numba.core.registry import CPUDispatcher

    return {
        f"{m.__name__.rsplit('.', 1)[-1]}.{n}": f
        for m in MODULES
        for n, f in vars(m).items()
        if isinstance(f, CPUDispatcher) and f.__module__ == m.__name__
    }


def _tie_caches() -> None:
    """Key every kernel's on-disk cache by the sources of all kernel modules and of the
    powertrain module (its tolerances) together (numba's own key: the function's file)."""
    files = [m.__file__ for m in (*MODULES, base, layout, _powertrain)]
    digest = hashlib.sha256()
    for f in files:
        assert f is not None
        digest.update(Path(f).read_bytes())
    stamp = digest.hexdigest()
    for d in dispatchers().values():
        cache_file = getattr(getattr(d, "_cache", None), "_cache_file", None)
        if cache_file is not None and hasattr(cache_file, "_source_stamp"):
            cache_file._source_stamp = stamp


_tie_caches()
