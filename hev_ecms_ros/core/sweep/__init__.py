"""Sweeps: the product of cycles × roads × strategies × horizons × seeds × vehicle variants,
each cell one ``core.evaluate`` run, executed on Dask (``dask.distributed``).

``spec`` (the SWEEP.yaml format, checked up front), ``cells`` (a cell, its stable key, what a
worker runs), ``store`` (records written as cells finish: resumable), ``run`` (the plan and its
execution on a LocalCluster or a scheduler), ``table`` (the tidy table, summary, figures).
Dask is imported only when a sweep runs.
"""

from hev_ecms_ros.core.sweep.cells import Cell, cell_key, config_digest, run_cell
from hev_ecms_ros.core.sweep.run import Case, Plan, SweepRun, dask_client, make_plan, run_sweep
from hev_ecms_ros.core.sweep.spec import (
    CycleItem,
    SweepSpec,
    VehicleVariant,
    load_spec,
    parse_spec,
)
from hev_ecms_ros.core.sweep.store import CellStore
from hev_ecms_ros.core.sweep.table import TIMING_COLUMNS, table_rows, write_outputs

__all__ = [
    "TIMING_COLUMNS",
    "Case",
    "Cell",
    "CellStore",
    "CycleItem",
    "Plan",
    "SweepRun",
    "SweepSpec",
    "VehicleVariant",
    "cell_key",
    "config_digest",
    "dask_client",
    "load_spec",
    "make_plan",
    "parse_spec",
    "run_cell",
    "run_sweep",
    "table_rows",
    "write_outputs",
]
