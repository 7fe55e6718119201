"""Torque-split candidates and the choice rule, shared by the ECMS and DP.

Candidates
----------
Per sample the decision is the motor torque; the engine delivers the rest of the shaft torque
(eq. 19-20 through ``Powertrain.evaluate``). :func:`build_candidates` gives, in this order,

* ``0`` (engine only; with a negative shaft torque: friction brake only),
* ``shaft_torque`` (pure electric, engine off; with a negative shaft torque: full regeneration),
* ``n_grid`` torques evenly spaced between the motor limits at the shaft speed.

:func:`evaluate_table` evaluates every candidate at a SoC (one vectorised ``evaluate``: the
single source of the physics).

The choice (eq. 24)
-------------------
:func:`choose_index` minimises the Hamiltonian ``H = P_f + β·P_batt`` over the feasible
candidates: ``P_f`` the fuel power (fuel rate × LHV, eq. 18) and ``P_batt`` the battery power the
cost prices (:data:`COSTS`, ``ecms.cost`` in config/ecms.yaml):

* ``electrochemical`` (default): ``V_oc·I``, the battery's chemical power (auxiliary load and
  I²R included, V_oc at the SoC before the step). Pontryagin's principle gives it: the costate
  multiplies dSoC/dt = −I/(3600 Q), so the Hamiltonian prices the charge the pack loses, and
  ``V_oc·I`` converts that charge into watts. The cost depends on the SoC (V_oc and R do).
* ``terminal``: ``P_b``, the battery terminal power for the motor (W, + = discharge), eq. 24 as
  the paper prints it. It depends on the SoC only through feasibility.

Ties go to the first candidate in the order above, so the choice is deterministic. If no
candidate is feasible (demand beyond engine + motor, battery limits) the *best effort* candidate
is chosen: no battery/SoC-limit violation first (a torque shortfall is preferred to draining or
overcharging the pack), then the fewest violated flags, then the largest motor torque for
traction (it leaves the least to the overloaded engine) or the smallest regeneration for
braking. Such a sample is a *shortfall* (``feasible`` False).

Which violation bits depend on the SoC (:func:`soc_dependent_flags`) tells the fast fixed-β run
and DP which infeasibilities a single evaluation at one SoC can rule out for good.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from hev_ecms_ros.core.ems import kernels
from hev_ecms_ros.core.ems.params import COSTS as COSTS
from hev_ecms_ros.core.powertrain import Powertrain, Violation
from hev_ecms_ros.core.powertrain.interface import PowertrainLike
from hev_ecms_ros.core.powertrain.powertrain import StepResult
from hev_ecms_ros.core.types import BoolArray, FloatArray, IntArray, flat


@dataclass(frozen=True)
class Candidates:
    """Motor-torque candidates for n samples: ``motor_torque`` has shape (n, n_grid + 2)."""

    shaft_speed: FloatArray  # (n,)
    shaft_torque: FloatArray  # (n,)
    motor_torque: FloatArray  # (n, c)

    def rows(self, start: int, stop: int) -> Candidates:
        """The candidates of samples [start, stop)."""
        return Candidates(
            self.shaft_speed[start:stop],
            self.shaft_torque[start:stop],
            self.motor_torque[start:stop],
        )


@dataclass(frozen=True)
class CandidateTable:
    """The outcome of every candidate, arrays of shape (n, c) (read-only broadcast views)."""

    fuel_power: FloatArray  # W
    battery_power: FloatArray  # W, + = discharge
    feasible: BoolArray
    violation: IntArray  # bitmask of powertrain.Violation
    soc_next: FloatArray
    chemical_power: FloatArray  # W, V_oc·I (aux included, + = discharge)


def check_cost(cost: str) -> str:
    """``cost`` if it names one of :data:`COSTS`, else ValueError."""
    if cost not in COSTS:
        raise ValueError(f"cost: must be one of {', '.join(COSTS)}, got {cost!r}")
    return cost


def priced_power(table: CandidateTable, cost: str) -> FloatArray:
    """The battery power the Hamiltonian prices with β under ``cost`` (W, + = discharge)."""
    return table.chemical_power if check_cost(cost) == "electrochemical" else table.battery_power


def soc_dependent_cost(cost: str) -> bool:
    """Whether the cost of a candidate depends on the SoC beyond its feasibility."""
    return check_cost(cost) == "electrochemical"


def hamiltonian(table: CandidateTable, beta: FloatArray, cost: str) -> FloatArray:
    """``P_f + β·P_batt`` of every candidate (β per row, shape (n,))."""
    return np.asarray(table.fuel_power + beta[:, None] * priced_power(table, cost))


def build_candidates(
    pt: PowertrainLike, shaft_speed: ArrayLike, shaft_torque: ArrayLike, n_grid: int
) -> Candidates:
    """Engine-only (0), pure-electric (= shaft torque) and ``n_grid`` torques on the limits."""
    if n_grid < 2:
        raise ValueError(f"n_candidates: need at least 2 grid torques, got {n_grid}")
    w = flat("shaft_speed", shaft_speed)
    t = flat("shaft_torque", shaft_torque)
    if w.shape != t.shape:
        raise ValueError(f"shaft_speed {w.shape} and shaft_torque {t.shape} differ in shape")
    lo, hi = pt.motor_torque_limits(w)
    t_min = np.broadcast_to(np.asarray(lo, dtype=np.float64), w.shape)
    t_max = np.broadcast_to(np.asarray(hi, dtype=np.float64), w.shape)
    frac = np.linspace(0.0, 1.0, n_grid)
    grid = t_min[:, None] + (t_max - t_min)[:, None] * frac[None, :]
    grid[:, 0] = t_min  # exact end points: never 1 ulp outside the envelope
    grid[:, -1] = t_max
    mt = np.concatenate([np.zeros((w.size, 1)), t[:, None], grid], axis=1)
    return Candidates(shaft_speed=w, shaft_torque=t, motor_torque=mt)


def evaluate_table(
    pt: PowertrainLike, cands: Candidates, soc: FloatArray, dt: float
) -> CandidateTable:
    """Every candidate of sample k evaluated at ``soc[k]`` (one vectorised evaluate)."""
    shape = cands.motor_torque.shape
    r = pt.evaluate(
        cands.shaft_speed[:, None],
        cands.shaft_torque[:, None],
        cands.motor_torque,
        soc[:, None],
        dt,
    )
    return table_of(r, shape)


def table_of(r: StepResult, shape: tuple[int, ...]) -> CandidateTable:
    """The CandidateTable of an evaluation of candidates of ``shape``."""
    return CandidateTable(
        fuel_power=np.broadcast_to(np.asarray(r.fuel_power, dtype=np.float64), shape),
        battery_power=np.broadcast_to(np.asarray(r.battery_power, dtype=np.float64), shape),
        feasible=np.broadcast_to(np.asarray(r.feasible, dtype=np.bool_), shape),
        violation=np.broadcast_to(np.asarray(r.violation), shape),
        soc_next=np.broadcast_to(np.asarray(r.soc_next, dtype=np.float64), shape),
        chemical_power=np.broadcast_to(np.asarray(r.chemical_power, dtype=np.float64), shape),
    )


def _popcount(v: IntArray) -> IntArray:
    x = np.asarray(v, dtype=np.int64)
    count = np.zeros(x.shape, dtype=np.int64)
    while np.any(x):
        count += x & 1
        x = x >> 1
    return count


def choose_index(
    table: CandidateTable,
    motor_torque: FloatArray,
    shaft_torque: FloatArray,
    beta: FloatArray,
    battery_flags: int = 0,
    *,
    cost: str = "electrochemical",
) -> tuple[IntArray, BoolArray]:
    """Column of the chosen candidate per row (eq. 24, best effort) and whether one was feasible.

    ``motor_torque`` (n, c) and ``shaft_torque`` (n,) rank the best-effort fallback;
    ``battery_flags`` are the violation bits that count as battery / SoC-limit violations;
    ``cost`` one of :data:`COSTS`.
    """
    h = hamiltonian(table, beta, cost)
    h = np.where(table.feasible & np.isfinite(h), h, np.inf)
    idx = np.argmin(h, axis=1).astype(np.int64)
    ok = np.isfinite(h[np.arange(h.shape[0]), idx])
    if not np.all(ok):
        rows = np.flatnonzero(~ok)
        vr = np.asarray(table.violation[rows], dtype=np.int64)
        nv = _popcount(vr)
        battery = ((vr & battery_flags) != 0).astype(np.float64)
        # best effort: protect the battery first (no battery/SoC-limit flag: a torque shortfall
        # is preferred to draining or overcharging the pack), then the fewest violated flags,
        # then most motor torque for traction (least left to an overloaded engine), least
        # regeneration for braking
        sign = np.where(shaft_torque[rows] > 0.0, -1.0, 1.0)
        secondary = sign[:, None] * motor_torque[rows]
        key = battery * 1e15 + nv.astype(np.float64) * 1e12 + np.clip(secondary, -1e11, 1e11)
        idx[rows] = np.argmin(key, axis=1)
    return idx, np.asarray(ok, dtype=np.bool_)


def choose_split(
    pt: PowertrainLike,
    cands: Candidates,
    soc: ArrayLike,
    beta: ArrayLike,
    dt: float = 1.0,
    cost: str = "electrochemical",
) -> tuple[FloatArray, BoolArray]:
    """Chosen motor torque per sample and whether a feasible split existed (vectorised)."""
    n = cands.shaft_speed.size
    s = np.broadcast_to(np.asarray(soc, dtype=np.float64), (n,)).copy()
    b = np.broadcast_to(np.asarray(beta, dtype=np.float64), (n,)).copy()
    pk = kernels.packed(pt)
    if pk is not None:  # the compiled path (same choices)
        check_cost(cost)
        kernels.check(cands.shaft_speed, cands.shaft_torque, cands.motor_torque, s, dt)
        st = kernels.static_table(pk, cands.shaft_speed, cands.shaft_torque, cands.motor_torque)
        idx, ok, _ = kernels.choose(pk, st, s, b, dt, cost, battery_flags(pt))
        return cands.motor_torque[np.arange(n), idx], ok
    table = evaluate_table(pt, cands, s, dt)
    flags = battery_flags(pt)
    idx, ok = choose_index(table, cands.motor_torque, cands.shaft_torque, b, flags, cost=cost)
    return cands.motor_torque[np.arange(n), idx], ok


def soc_dependent_flags(pt: PowertrainLike) -> int:
    """Violation bits that may depend on the SoC (-1: unknown, treat every bit as such)."""
    flags = getattr(pt, "soc_dependent_violations", None)
    if flags is not None:
        return int(flags)
    if isinstance(pt, Powertrain):
        return int(Violation.BATTERY_CURRENT | Violation.BATTERY_POWER | Violation.SOC_LIMIT)
    return -1


def battery_flags(pt: PowertrainLike) -> int:
    """Bits counted as battery / SoC-limit violations in the best-effort ranking (0: none)."""
    flags = soc_dependent_flags(pt)
    return 0 if flags < 0 else flags


def soc_window(pt: PowertrainLike) -> tuple[float, float]:
    """The battery's usable SoC window if the powertrain exposes it, else [0, 1] (guesses only)."""
    battery = getattr(getattr(pt, "params", None), "battery", None)
    lo = getattr(battery, "soc_min", None)
    hi = getattr(battery, "soc_max", None)
    if isinstance(lo, float) and isinstance(hi, float) and 0.0 <= lo < hi <= 1.0:
        return lo, hi
    return 0.0, 1.0
