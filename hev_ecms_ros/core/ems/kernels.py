"""Compiled kernels (numba) for the hot paths of the energy management, and the switch.

This module is the Python face of every compiled kernel (packing the powertrain, the input
checks, the static tables, the runs, the DP passes) so that callers have one place to call and
one numba/numpy switch; at ~600 lines it is at the size limit the package keeps, the kernels
themselves live in :mod:`._jit`, one module per concern.

The numpy implementation (``Powertrain.evaluate``, ``candidates.choose_index``, the vectorised
fixed-β run, ``dp._stage``, DP's node step ``dp.grid_step``) is the reference; the kernels of
:mod:`._jit` repeat its arithmetic operation for operation, sample by sample, so that the
choices, fuel and SoC are the same (the tests compare both paths on the scenarios and on
generated demands).

What is compiled
----------------
* the physics of one candidate, split into its SoC-independent part (fuel power, battery
  terminal power P_b, the violation bits that do not depend on the SoC) and the battery part
  (current, next SoC, the battery and SoC-limit bits);
* the choice of eq. 24 per sample for either cost (``electrochemical`` V_oc·I or ``terminal``
  P_b), same candidate order, first candidate on ties, the same best-effort ranking; a
  candidate whose cost is bounded below (with a margin far beyond rounding) by more than the
  best cost found is not priced (it cannot be the argmin);
* the fixed-β run by its definition (sample by sample, each next SoC the chosen candidate's
  own): from the demand in one pass (:func:`run_fused`: candidates built in the kernel, each
  evaluated once, the chosen split's fields from that evaluation), or over a table
  (:func:`run_table`) with β given per sample or from the SoC feedback law;
* the runs of a β solve (:class:`RunStore`): each records per sample the β interval over which
  its choice is the strict argmin by a margin (every cost is a line in β at a given state), and
  a later run at a β inside those intervals takes the samples over instead of pricing them,
  as long as it is at the same state (the same choices so far);
* DP's stage cost, backward and forward passes;
* the whole per-sample step of the node (candidates, evaluation, choice, the chosen split's
  StepResult from the same evaluation) in one call.

:class:`StaticTable` holds the SoC- and β-independent part of every candidate of a demand, per
row the candidates a feasible choice can take, and the sample constants. It is built once per
demand (its arguments checked then) and reused: by every β run of a solve, by every segment of
an onboard run and, as rows of the cycle's table, by the solves on the true future. A run over
it checks only its own SoC, β and time step.

The switch
----------
:func:`backend` (:mod:`hev_ecms_ros.core.backend`, shared with the Markov walk) is ``"numba"``
or ``"numpy"``: the environment variable ``HEV_ECMS_KERNELS`` if set, else ``ecms.kernels`` of
config/ecms.yaml. The kernels serve the package's own
:class:`~hev_ecms_ros.core.powertrain.Powertrain` only; any other ``PowertrainLike`` (a test
double) takes the numpy path. Compiled code is cached on disk by numba (``cache=True``, numba's
default place: ``__pycache__`` beside this package, or numba's user cache where that is not
writable), so a process compiles once per machine, not once per run.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any

import numpy as np

from hev_ecms_ros.core.backend import BACKENDS, ENV, backend
from hev_ecms_ros.core.ems import kernel_layout as layout
from hev_ecms_ros.core.ems.kernel_layout import FeedbackGains, Packed
from hev_ecms_ros.core.powertrain.interface import PowertrainLike
from hev_ecms_ros.core.powertrain.powertrain import Powertrain, StepResult
from hev_ecms_ros.core.types import BoolArray, FloatArray, IntArray

__all__ = ["BACKENDS", "ENV", "FeedbackGains", "Packed", "backend"]


def _jit() -> Any:
    from hev_ecms_ros.core.ems import _jit as jit

    return jit


def packed(pt: PowertrainLike) -> Packed | None:
    """The packed powertrain for the kernels, or None: the numpy path (backend ``numpy``, or
    a powertrain other than :class:`Powertrain`)."""
    if type(pt) is not Powertrain or backend() != "numba":
        return None
    cached = pt.__dict__.get("_kernel_pack")
    if cached is None:
        cached = pack(pt)
        pt.__dict__["_kernel_pack"] = cached
    return cached


def pack(pt: Powertrain) -> Packed:
    """The powertrain's parameters and tables as the named tuple the kernels take."""
    p = pt.params
    eng, mot, bat = p.engine, p.motor, p.battery
    sc = np.zeros(layout.N_SCALARS)
    sc[layout.S_ENG_MIN_SPEED] = eng.min_speed
    sc[layout.S_ENG_MAX_SPEED] = eng.max_speed
    sc[layout.S_ENG_MAX_POWER] = eng.max_power
    sc[layout.S_MOT_MAX_TORQUE] = mot.max_torque
    sc[layout.S_MOT_MAX_POWER] = mot.max_power
    sc[layout.S_ETA_GB] = p.transmission.efficiency
    sc[layout.S_ETA_MB] = p.converter_efficiency
    sc[layout.S_AUX] = p.aux_power
    sc[layout.S_CAPACITY_AH] = bat.capacity_ah
    sc[layout.S_MAX_DIS_I] = bat.max_discharge_current
    sc[layout.S_MAX_CHG_I] = bat.max_charge_current
    sc[layout.S_V_MIN] = bat.min_voltage
    sc[layout.S_V_MAX] = bat.max_voltage
    sc[layout.S_SOC_MIN] = bat.soc_min
    sc[layout.S_SOC_MAX] = bat.soc_max
    sc[layout.S_FUEL_MAP] = 1.0 if eng.fuel_model == "map" else 0.0
    sc[layout.S_LOSS_MAP] = 1.0 if mot.loss_model == "map" else 0.0
    sc[layout.S_LHV] = eng.lower_heating_value
    e, m = pt.engine, pt.motor

    def a(x: Any) -> FloatArray:
        return np.ascontiguousarray(np.asarray(x, dtype=np.float64))

    return Packed(
        tuple(float(x) for x in sc),  # a tuple of floats: no reference counting in the kernels
        a(e._fl_w),
        a(e._fl_t),
        a(e.fit_speed),
        a(e.fit_c1),
        a(e.fit_c2),
        a(e.fit_c3),
        a(e.map.speeds),
        a(e.map.torques),
        a(e.map.values),
        a(m.fit_speed),
        a(m.fit_u),
        a(m.map.speeds),
        a(m.map.torques),
        a(m.map.values),
        a(pt._soc_bp),
        a(pt._voc),
        a(pt._r_dis),
        a(pt._r_chg),
    )


def check(w: Any, ts: Any, mt: Any, soc: Any, dt: float) -> None:
    """The argument checks of ``Powertrain.evaluate`` (same messages) before a kernel runs."""
    check_demand(w, ts, mt)
    check_soc(soc)
    check_dt(dt)


def check_demand(w: Any, ts: Any, mt: Any) -> None:
    """``check``'s tests of the shaft demand and the motor torques (once per table)."""
    for name, arr in (("shaft_speed", w), ("shaft_torque", ts), ("motor_torque", mt)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name}: contains NaN or infinite values")
    if np.any(np.asarray(w) < 0.0):
        raise ValueError("shaft_speed: negative values are not allowed")


def check_soc(soc: Any) -> None:
    """``check``'s tests of the SoC."""
    s = np.asarray(soc)
    if not np.all(np.isfinite(s)):
        raise ValueError("soc: contains NaN or infinite values")
    if np.any((s < 0.0) | (s > 1.0)):
        raise ValueError("soc: must lie in [0, 1]")


def check_dt(dt: float) -> None:
    """``check``'s test of the time step alone."""
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt: must be a positive finite number of seconds, got {dt}")


def check_scalars(w: float, ts: float, soc: float, dt: float) -> None:
    """``check`` of one sample given as Python floats (the node's step: no numpy per call)."""
    for name, x in (("shaft_speed", w), ("shaft_torque", ts), ("soc", soc)):
        if not math.isfinite(x):
            raise ValueError(f"{name}: contains NaN or infinite values")
    if w < 0.0:
        raise ValueError("shaft_speed: negative values are not allowed")
    if not 0.0 <= soc <= 1.0:
        raise ValueError("soc: must lie in [0, 1]")
    check_dt(dt)


COSTS_CODE = {"electrochemical": 0, "terminal": 1}

# StepResult float fields in the order of _jit.evaluate_flat's rows
FIELDS = (
    "engine_torque",
    "engine_speed",
    "engine_on",
    "engine_power",
    "fuel_rate",
    "fuel_power",
    "motor_torque",
    "motor_speed",
    "motor_power_electric",
    "battery_power",
    "battery_current",
    "chemical_power",
    "open_circuit_voltage",
    "battery_voltage",
    "soc_next",
    "brake_power",
    "clutch_slip_power",
)


def _f(x: Any) -> FloatArray:
    return np.ascontiguousarray(np.asarray(x, dtype=np.float64).reshape(-1))


def evaluate(
    pk: Packed, w: Any, ts: Any, tm: Any, soc: Any, dt: float, shape: tuple[int, ...] | None = None
) -> StepResult:
    """``Powertrain.evaluate`` of 1-D arrays of equal length (arguments already checked)."""
    out, viol = _jit().evaluate_flat(_f(w), _f(ts), _f(tm), _f(soc), float(dt), pk)
    res = _result(out, viol)
    if shape is None:
        return res
    return StepResult(**{k: np.reshape(getattr(res, k), shape) for k in res.__dataclass_fields__})


def sample_evaluator(pt: PowertrainLike) -> Callable[..., StepResult]:
    """``evaluate(shaft_speed, shaft_torque, motor_torque, soc, dt)`` of one sample given as
    floats: the compiled evaluation when the kernels are selected (``Powertrain.evaluate``'s
    arithmetic and its input checks), else ``pt.evaluate`` itself (the plant's evaluation)."""
    pk = packed(pt)
    if pk is None:
        return pt.evaluate

    def compiled(w: float, ts: float, tm: float, soc: float, dt: float) -> StepResult:
        check_scalars(w, ts, soc, dt)
        if not math.isfinite(tm):
            raise ValueError("motor_torque: contains NaN or infinite values")
        return evaluate(pk, w, ts, tm, soc, dt)

    return compiled


def evaluate_rows(
    pk: Packed, table: StaticTable, mt: FloatArray, soc: FloatArray, dt: float
) -> StepResult:
    """:func:`evaluate` of one split per sample of ``table`` (motor torque ``mt``, SoC before
    it ``soc``), from the sample constants the table holds."""
    out, viol = _jit().evaluate_rows(
        table.sample_constants,
        table.shaft_speed,
        table.shaft_torque,
        _f(mt),
        _f(soc),
        float(dt),
        pk,
    )
    return _result(out, viol)


@dataclass(frozen=True)
class StaticTable:
    """The SoC- and β-independent part of every candidate of n samples, (n, c) arrays, and per
    row the candidates a feasible choice can take (``_jit._compact_row``). Built by
    :func:`static_table` / :func:`static_grid` from checked inputs (finite, shaft speed >= 0):
    a run over it checks only its own SoC, β and time step."""

    fuel_power: FloatArray  # W
    battery_power: FloatArray  # W, P_b
    violation: IntArray  # the SoC-independent violation bits
    shaft_speed: FloatArray  # (n,)
    shaft_torque: FloatArray  # (n,)
    motor_torque: FloatArray  # (n, c), the candidates
    compact_start: IntArray  # (n + 1,), row k's compact candidates at [start[k], start[k + 1])
    compact_fuel_power: FloatArray  # (m,), row after row
    compact_battery_power: FloatArray  # (m,)
    compact_column: IntArray  # (m,), their columns in the rows above
    sample_constants: FloatArray  # (n, _jit.N_CONSTS), what evaluate computes per sample
    row_bounds: FloatArray  # (n, 3), per row its compact candidates' min P_b, max P_b, max |P_f|

    def rows(self, start: int, stop: int) -> StaticTable:
        """The table of samples [start, stop) (views: a slice of a cycle's table is the table of
        that slice of the cycle, row by row the same numbers; the compact candidates stay where
        they are, the row starts point into them)."""
        per_row = {
            f: getattr(self, f)[start:stop]
            for f in self.__dataclass_fields__
            if not f.startswith("compact_")
        }
        return StaticTable(
            compact_start=self.compact_start[start : stop + 1],
            compact_fuel_power=self.compact_fuel_power,
            compact_battery_power=self.compact_battery_power,
            compact_column=self.compact_column,
            **per_row,
        )

    def compact_row(self, k: int) -> tuple[FloatArray, FloatArray, IntArray]:
        """Row k's compact candidates: (fuel power, P_b, columns)."""
        a, b = int(self.compact_start[k]), int(self.compact_start[k + 1])
        return (
            self.compact_fuel_power[a:b],
            self.compact_battery_power[a:b],
            self.compact_column[a:b],
        )

    @property
    def size(self) -> int:
        return int(self.shaft_speed.size)


def _table(w1: FloatArray, t1: FloatArray, m2: FloatArray, arrays: tuple[Any, ...]) -> StaticTable:
    pf, pb, sv, kt, start, pfc, pbc, col, bounds = (
        arrays  # the table kernels' (compacted as filled)
    )
    return StaticTable(pf, pb, sv, w1, t1, m2, start, pfc, pbc, col, kt, bounds)


def static_table(pk: Packed, w: Any, ts: Any, mt: Any) -> StaticTable:
    """The :class:`StaticTable` of candidates ``mt`` (n, c) for shaft speed/torque (n,)."""
    w1, t1 = _f(w), _f(ts)
    m2 = np.ascontiguousarray(np.asarray(mt, dtype=np.float64).reshape(w1.size, -1))
    check_demand(w1, t1, m2)
    return _table(w1, t1, m2, _jit().static_table(w1, t1, m2, pk))


def grid_inputs(w: Any, ts: Any, n_grid: int) -> tuple[FloatArray, FloatArray]:
    """Shaft speed and torque as the kernels' 1-D arrays, with the checks (and messages) of
    ``candidates.build_candidates`` and ``Powertrain.evaluate``."""
    from hev_ecms_ros.core.types import flat

    if n_grid < 2:
        raise ValueError(f"n_candidates: need at least 2 grid torques, got {n_grid}")
    w1 = np.ascontiguousarray(flat("shaft_speed", w))
    t1 = np.ascontiguousarray(flat("shaft_torque", ts))
    if w1.shape != t1.shape:
        raise ValueError(f"shaft_speed {w1.shape} and shaft_torque {t1.shape} differ in shape")
    if np.any(w1 < 0.0):
        raise ValueError("shaft_speed: negative values are not allowed")
    return w1, t1


def static_grid(pk: Packed, w: Any, ts: Any, n_grid: int) -> StaticTable:
    """The :class:`StaticTable` of ``candidates.build_candidates(pt, w, ts, n_grid)``, the
    candidates built in the kernel (the same torques)."""
    w1, t1 = grid_inputs(w, ts, n_grid)
    m2, *arrays = _jit().static_grid(w1, t1, _frac(n_grid), pk)
    return _table(w1, t1, m2, tuple(arrays))


def choose(
    pk: Packed,
    table: StaticTable,
    soc: Any,
    beta: Any,
    dt: float,
    cost: str,
    battery_flags: int,
) -> tuple[IntArray, BoolArray, FloatArray]:
    """choose_index of every row at its SoC: (column, feasible, the chosen next SoC)."""
    n = table.shaft_speed.size
    s = np.ascontiguousarray(np.broadcast_to(np.asarray(soc, dtype=np.float64), (n,)))
    b = np.ascontiguousarray(np.broadcast_to(np.asarray(beta, dtype=np.float64), (n,)))
    idx, ok, nxt = _jit().choose_rows(
        table.fuel_power,
        table.battery_power,
        table.violation,
        table.shaft_torque,
        table.motor_torque,
        s,
        b,
        float(dt),
        COSTS_CODE[cost],
        int(battery_flags),
        pk,
    )
    return idx, ok, nxt


NO_FEEDBACK = FeedbackGains(0.0, 0.0, 0.0, 0.0)


def run_table(
    pk: Packed,
    table: StaticTable,
    soc0: float,
    beta: FloatArray | None,
    dt: float,
    cost: str,
    battery_flags: int,
    feedback: tuple[float, FeedbackGains, FloatArray, FloatArray] | None = None,
) -> tuple[IntArray, FloatArray, BoolArray, FloatArray]:
    """The run over ``table`` sample by sample: (columns (n,), SoC (n + 1,), feasible (n,), β
    (n,)). β per sample is ``beta`` (n,), or with ``feedback`` = (β̂, the gains (k_p, kinetic
    SoC per v², β_min, β_max), speed (n,), SoC reference x_ref (n,)) the SoC feedback of
    ``ems.feedback``."""
    n = table.size
    if feedback is None:
        assert beta is not None
        b = np.ascontiguousarray(np.broadcast_to(np.asarray(beta, dtype=np.float64), (n,)))
        on, beta_hat, fb, speed, target = False, 0.0, NO_FEEDBACK, b, b
    else:
        on, b = True, np.zeros(1)
        beta_hat, speed, target = float(feedback[0]), _f(feedback[2]), _f(feedback[3])
        fb = FeedbackGains(*(float(x) for x in feedback[1]))
        if target.size != speed.size:
            raise ValueError(f"SoC reference: {target.size} samples for {speed.size}")
    idx, soc, ok, betas = _jit().run_table(
        table.compact_start,
        table.compact_fuel_power,
        table.compact_battery_power,
        table.compact_column,
        table.fuel_power,
        table.battery_power,
        table.violation,
        table.shaft_torque,
        table.motor_torque,
        float(soc0),
        b,
        on,
        beta_hat,
        fb,
        speed,
        target,
        float(dt),
        COSTS_CODE[cost],
        int(battery_flags),
        pk,
    )
    return idx, soc, ok, betas


def run_fixed(
    pk: Packed,
    table: StaticTable,
    soc0: float,
    beta: FloatArray,
    dt: float,
    cost: str,
    battery_flags: int,
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """The fixed-β run sample by sample: (motor torque (n,), SoC (n + 1,), feasible (n,))."""
    idx, soc, ok, _ = run_table(pk, table, soc0, beta, dt, cost, battery_flags)
    mt = table.motor_torque[np.arange(table.size), idx]
    return mt, soc, ok


@dataclass(frozen=True)
class CertifiedRun:
    """A fixed-β run over a table from a start SoC (:meth:`RunStore.run`): per sample the
    chosen column and the β interval [lo, hi] over which that choice, from that state, is the
    strict argmin by a margin (``_jit._choose``), the SoC trajectory."""

    beta: float
    column: IntArray  # (n,)
    soc: FloatArray  # (n + 1,)
    lo: FloatArray  # (n,)
    hi: FloatArray  # (n,)
    reused: int  # leading samples taken over from earlier runs of the store

    def motor_torque(self, table: StaticTable) -> FloatArray:
        return table.motor_torque[np.arange(table.size), self.column]


class RunStore:
    """Fixed-β runs over one table from one start SoC (a solve's), each reusing the earlier
    ones where it can: while a run at the same state (the same choices so far) holds the new β
    in the β interval of its choice, the new run makes that choice too (same state, same choice,
    same next SoC; ``_jit.run_stored``). Every run is :func:`run_fixed`'s, bit for bit."""

    def __init__(self, table: StaticTable, soc0: float, capacity: int = 16) -> None:
        n = table.size
        self.table, self.soc0, self.count = table, float(soc0), 0
        self._cols = np.empty((capacity, n), dtype=np.int64)
        self._poss = np.empty((capacity, n), dtype=np.int64)  # positions in the compact rows
        self._socs = np.empty((capacity, n + 1))
        self._los = np.empty((capacity, n))
        self._his = np.empty((capacity, n))
        self._betas = np.empty(capacity)

    def run(
        self, pk: Packed, beta: float, dt: float, cost: str, battery_flags: int
    ) -> CertifiedRun:
        k = self.count
        if k == self._cols.shape[0]:  # full: twice the rows, the runs so far kept
            self._cols, self._poss, self._socs, self._los, self._his, self._betas = (
                np.concatenate([a, np.empty_like(a)])
                for a in (self._cols, self._poss, self._socs, self._los, self._his, self._betas)
            )
        self._socs[k, 0] = self.soc0
        t = self.table
        q0 = _jit().run_stored(
            t.compact_start,
            t.compact_fuel_power,
            t.compact_battery_power,
            t.compact_column,
            t.row_bounds,
            t.fuel_power,
            t.battery_power,
            t.violation,
            t.shaft_torque,
            t.motor_torque,
            self._cols,
            self._poss,
            self._socs,
            self._los,
            self._his,
            self._betas,
            k,
            float(beta),
            float(dt),
            COSTS_CODE[cost],
            int(battery_flags),
            pk,
        )
        self.count = k + 1
        return CertifiedRun(
            float(beta), self._cols[k], self._socs[k], self._los[k], self._his[k], int(q0)
        )


def _result(out: FloatArray, viol: IntArray) -> StepResult:
    rows = {name: out[i] for i, name in enumerate(FIELDS)}
    on = rows.pop("engine_on") > 0.5
    return StepResult(engine_on=on, feasible=viol == 0, violation=viol, **rows)


def run_fused(
    pk: Packed,
    w: FloatArray,
    ts: FloatArray,
    n_grid: int,
    soc0: float,
    beta: FloatArray,
    dt: float,
    cost: str,
    battery_flags: int,
) -> tuple[FloatArray, FloatArray, StepResult]:
    """The fixed-β run from the shaft demand (``grid_inputs``) in one compiled pass, each
    candidate evaluated once: (motor torque (n,), SoC (n + 1,), the chosen splits'
    StepResult)."""
    # a writable copy: the array type split_one passes (one compiled run_fused for both)
    b = np.array(np.broadcast_to(np.asarray(beta, dtype=np.float64), w.shape))
    mt, soc, _, _, out, viol = _jit().run_fused(
        w, ts, _frac(n_grid), float(soc0), b, float(dt), COSTS_CODE[cost], int(battery_flags), pk
    )
    return mt, soc, _result(out, viol)


@lru_cache(maxsize=8)
def _frac(n_grid: int) -> FloatArray:
    f = np.linspace(0.0, 1.0, n_grid)
    f.setflags(write=False)
    return f


def split_one(
    pk: Packed,
    w: float,
    ts: float,
    n_grid: int,
    soc: float,
    beta: float,
    dt: float,
    cost: str,
    battery_flags: int,
) -> tuple[float, float, bool, StepResult]:
    """The ECMS step of one sample from its shaft demand in one compiled call: (motor torque,
    next SoC, feasible, the chosen split's StepResult as 0-d arrays)."""
    mt, nxt, ok, _, fields, viol = _jit().split_one(
        float(w),
        float(ts),
        _frac(n_grid),
        float(soc),
        float(beta),
        float(dt),
        COSTS_CODE[cost],
        int(battery_flags),
        pk,
    )
    rows = {name: np.asarray(fields[i]) for i, name in enumerate(FIELDS)}
    on = np.asarray(rows.pop("engine_on") > 0.5)
    v = np.asarray(np.int64(viol))
    res = StepResult(engine_on=on, feasible=np.asarray(v == 0), violation=v, **rows)
    return float(mt), float(nxt), bool(ok), res


def with_stage_power(table: StaticTable, shortfall_price: float | FloatArray) -> StaticTable:
    """``table`` with DP's stage power in place of the fuel power: + ``shortfall_price`` W per
    watt the engine delivers beyond its full load (``dp.overload_power`` of every candidate,
    from the sample constants: (T_s − T_m − T_max)·ω_run where the ENGINE_TORQUE bit is set;
    one price, or one per sample: ``dp.stage_prices``). Only candidates with that
    SoC-independent bit change: the best effort's stage cost."""
    price = np.ascontiguousarray(np.broadcast_to(_f(shortfall_price), (table.size,)))
    # the engine runs (moving, T_m applied): over = (T_s − T_m − te_max)·w_run (SampleConsts)
    fuel = _jit().stage_power(
        table.fuel_power, table.violation, table.shaft_torque, table.motor_torque,
        table.sample_constants, price, int(layout.V_ENGINE_TORQUE),
    )  # fmt: skip
    return replace(table, fuel_power=fuel)


def unavoidable_shortfall(
    pk: Packed,
    table: StaticTable,
    columns: tuple[IntArray, IntArray],
    grid: FloatArray,
    s_min: float,
    step: float,
    dt: float,
) -> BoolArray:
    """dp.unavoidable_shortfall compiled: per row of ``table``, whether no candidate of its
    ``columns`` (:func:`dp_columns`) is feasible at any node of ``grid`` (``s_min`` + ``step``
    · node)."""
    ptr, idx = columns
    out: BoolArray = _jit().unavoidable(
        table.battery_power, table.violation, ptr, idx, _f(grid), float(s_min), float(step),
        float(dt), pk,
    )  # fmt: skip
    return out


def dp_columns(table: StaticTable) -> tuple[IntArray, IntArray]:
    """dp.solve_dp's candidate columns per row of ``table`` as CSR (row start (n + 1,),
    columns): those without a SoC-independent violation (all where none is left), the first
    of equal motor torques kept, in column order."""
    ptr, idx = _jit().dp_columns(table.violation, table.motor_torque)
    return ptr, idx


def dp_band(
    pk: Packed,
    table: StaticTable,
    columns: tuple[IntArray, IntArray],
    grid: FloatArray,
    soc0: float,
    s_min: float,
    step: float,
    dt: float,
) -> tuple[IntArray, IntArray]:
    """The node band of every cost-to-go row from ``soc0`` (``_jit.dp_band``): (lo, hi)
    (n + 1,), inclusive."""
    ptr, idx = columns
    lo, hi = _jit().dp_band(
        table.battery_power, table.violation, ptr, idx, _f(grid), float(soc0), float(s_min),
        float(step), float(dt), pk,
    )  # fmt: skip
    return lo, hi


def whole_grid(n: int, n_grid: int) -> tuple[IntArray, IntArray]:
    """The band of every node of every row (the whole-grid passes)."""
    return np.zeros(n + 1, dtype=np.int64), np.full(n + 1, n_grid - 1, dtype=np.int64)


def end_floor(j_end: FloatArray, grid: FloatArray) -> float:
    """DP's feasible floor at the end, b_N: the lowest node of finite terminal cost (the lowest
    node when there is none)."""
    fin = np.flatnonzero(np.isfinite(j_end))
    return float(grid[fin[0]] if fin.size else grid[0])


def dp_floor(
    pk: Packed,
    table: StaticTable,
    columns: tuple[IntArray, IntArray],
    grid: FloatArray,
    j_end: FloatArray,
    dt: float,
) -> FloatArray:
    """The feasible floor of every cost-to-go row (n + 1,), dp._floors compiled."""
    ptr, idx = columns
    fl: FloatArray = _jit().dp_floor(
        table.battery_power, table.violation, ptr, idx, _f(grid),
        end_floor(_f(j_end), _f(grid)), float(dt), pk,
    )  # fmt: skip
    return fl


def dp_backward(
    pk: Packed,
    table: StaticTable,
    columns: tuple[IntArray, IntArray],
    grid: FloatArray,
    j_end: FloatArray,
    s_min: float,
    step: float,
    dt: float,
    battery_flags: int,
    band: tuple[IntArray, IntArray],
    floor: FloatArray | None = None,
) -> tuple[FloatArray, bool]:
    """DP's backward pass over the rows' ``band`` (``_jit.dp.OUTSIDE`` outside it) with the
    rows' feasible floors ``floor`` (:func:`dp_floor` when not given): (the cost-to-go table,
    whether no value in the band depends on a node outside it)."""
    ptr, idx = columns
    fl = dp_floor(pk, table, columns, grid, j_end, dt) if floor is None else floor
    jtab, inside = _jit().dp_backward(
        table.fuel_power, table.battery_power, table.violation, table.shaft_torque,
        table.motor_torque, ptr, idx, _f(grid), _f(j_end), _f(fl), float(s_min), float(step),
        float(dt), int(battery_flags), pk, band[0], band[1],
    )  # fmt: skip
    return jtab, bool(inside)


def dp_passes(
    pk: Packed,
    table: StaticTable,
    columns: tuple[IntArray, IntArray],
    grid: FloatArray,
    j_end: FloatArray,
    soc0: float,
    s_min: float,
    step: float,
    dt: float,
    battery_flags: int,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """DP's backward pass (the cost-to-go table and its rows' feasible floors, :func:`dp_floor`)
    and forward pass: (table, floors, motor torque, SoC).
    The backward pass covers the band reachable from ``soc0`` (:func:`dp_band`); where a value
    of either pass depended on a node outside it, both are repeated over the whole grid, so the
    choices, the SoC and the table in the band are the whole-grid passes' bit for bit either
    way (outside the band the table holds ``_jit.dp.OUTSIDE``)."""
    ptr, idx = columns
    band = dp_band(pk, table, columns, grid, soc0, s_min, step, dt)
    fl = dp_floor(pk, table, columns, grid, j_end, dt)
    for attempt in range(2):
        if attempt:
            band = whole_grid(table.size, grid.size)
        jtab, inside = dp_backward(
            pk, table, columns, grid, j_end, s_min, step, dt, battery_flags, band, fl
        )
        if not inside:
            continue
        mt, soc, inside = _jit().dp_forward(
            table.fuel_power, table.battery_power, table.violation, table.shaft_torque,
            table.motor_torque, ptr, idx, jtab, fl, float(soc0), float(s_min), float(step),
            float(dt), int(battery_flags), pk,
        )  # fmt: skip
        if inside:
            break
    return jtab, fl, mt, soc
