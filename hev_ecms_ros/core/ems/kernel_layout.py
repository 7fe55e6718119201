"""The named data of the compiled kernels (:mod:`._jit`): what each tuple they pass holds, in
one place; importing it loads no numba (``kernels`` packs with it on either backend).

The kernels pass their data as NamedTuples (numba types them as tuples with named fields:
a field read is a static tuple access, so the compiled code is that of a plain tuple) and the
scalar vector ``sc`` of the packed powertrain as a tuple of floats indexed by the ``S_*``
constants. The tolerances of the powertrain model are imported from
:mod:`hev_ecms_ros.core.powertrain.powertrain`, the one place they are defined (numba reads a
module global as a compile-time constant).
"""

from __future__ import annotations

from typing import Any, NamedTuple

from hev_ecms_ros.core.powertrain.powertrain import CURRENT_TOL, ENGINE_ON_TORQUE, TORQUE_TOL

__all__ = ["CURRENT_TOL", "ENGINE_ON_TORQUE", "TORQUE_TOL"]


# indices into the scalar vector sc (kernels.pack fills it)
S_ENG_MIN_SPEED = 0
S_ENG_MAX_SPEED = 1
S_ENG_MAX_POWER = 2
S_MOT_MAX_TORQUE = 3
S_MOT_MAX_POWER = 4
S_ETA_GB = 5
S_ETA_MB = 6
S_AUX = 7
S_CAPACITY_AH = 8
S_MAX_DIS_I = 9
S_MAX_CHG_I = 10
S_V_MIN = 11
S_V_MAX = 12
S_SOC_MIN = 13
S_SOC_MAX = 14
S_FUEL_MAP = 15  # 1.0: engine fuel from the measured map, 0.0: eq. 18 fit
S_LOSS_MAP = 16  # 1.0: motor loss from the measured map, 0.0: eq. 15 fit
S_LHV = 17
N_SCALARS = 18

# the violation bits (powertrain.Violation's values)
V_MOTOR_TORQUE = 1
V_ENGINE_TORQUE = 2
V_ENGINE_NEGATIVE = 4
V_ENGINE_SPEED = 8
V_BATTERY_CURRENT = 16
V_BATTERY_POWER = 32
V_SOC_LIMIT = 64
V_DEMAND = 128

# the costs of eq. 24 (kernels.COSTS_CODE)
COST_ELECTROCHEMICAL = 0
COST_TERMINAL = 1

NO_BOUNDS = (0.0, 0.0, 0.0)  # _choose without track: no row bounds

N_FIELDS = 17  # float fields of evaluate_flat's output, in kernels.FIELDS order


class Packed(NamedTuple):
    """The packed powertrain (``kernels.pack``): its scalars and tables."""

    sc: Any  # tuple of N_SCALARS floats, indexed by S_*
    fl_w: Any  # engine full-load curve: speeds (rad/s)
    fl_t: Any  # ... and torques (N·m)
    e_fs: Any  # engine fit (eq. 18): speeds
    e_c1: Any  # ... coefficient c1 (W)
    e_c2: Any  # ... c2
    e_c3: Any  # ... c3
    e_mw: Any  # engine fuel map: speeds
    e_mt: Any  # ... torques
    e_mz: Any  # ... fuel power (speeds × torques)
    m_fs: Any  # motor fit (eq. 15): speeds
    m_u: Any  # ... coefficients (5, speeds): u6, u5+, u4+, u5-, u4-
    m_mw: Any  # motor loss map: speeds
    m_mt: Any  # ... torques
    m_mz: Any  # ... loss (speeds × torques)
    soc_bp: Any  # battery SoC grid
    voc: Any  # ... open-circuit voltage on it
    r_dis: Any  # ... discharge resistance
    r_chg: Any  # ... charge resistance


class ConstsTables(NamedTuple):
    """The tables _sample_consts reads, out of the packed tuple once before a loop."""

    fl_w: Any
    fl_t: Any
    e_fs: Any
    e_c1: Any
    e_c2: Any
    e_c3: Any
    e_mw: Any
    m_fs: Any
    m_u: Any
    m_mw: Any


class SampleTables(NamedTuple):
    """The tables the per-split evaluation reads (maps, battery), out of the packed tuple."""

    e_mt: Any
    e_mz: Any
    m_mt: Any
    m_mz: Any
    soc_bp: Any
    voc: Any
    r_dis: Any
    r_chg: Any


class SampleConsts(NamedTuple):
    """What evaluate computes from the shaft demand alone (one sample)."""

    moving: Any  # bool: shaft speed > 0
    w_run: Any  # engine speed if it runs (rad/s)
    te_max: Any  # engine torque limit at w_run
    t_lim: Any  # motor torque limit at the shaft speed
    over_speed: Any  # bool: shaft speed above the engine's
    demand_bad: Any  # bool: demand beyond the capability
    p_wheel: Any  # power at the wheels side of the gearbox (W)
    ei: Any  # int: engine map column
    efw: Any  # ... its fraction
    c1: Any  # engine fit coefficients at w_run
    c2: Any
    c3: Any
    mi: Any  # int: motor map column
    mfw: Any  # ... its fraction
    u6: Any  # motor fit coefficients at the shaft speed
    u5p: Any
    u4p: Any
    u5m: Any
    u4m: Any


N_CONSTS = 19  # the fields of SampleConsts, stored per row of a static table


class BatteryConsts(NamedTuple):
    """The battery quantities of one SoC."""

    voc: Any  # V
    r_dis: Any  # Ω
    r_chg: Any  # Ω
    i_dis: Any  # A, the largest discharge current
    i_chg: Any  # A, the largest charge current


class Powers(NamedTuple):
    """The SoC-independent powers of one split (``finish``)."""

    pf: Any  # fuel power (W)
    p_b: Any  # battery terminal power P_b (W)
    bits: Any  # int: the SoC-independent violation bits
    p_em: Any  # motor electric power (W)
    brake: Any  # friction brake power (W)
    slip: Any  # clutch slip power (W)


class Candidate(NamedTuple):
    """One evaluated candidate motor torque of a sample (``_candidate``)."""

    tm: Any  # applied motor torque
    te: Any  # engine torque
    on: Any  # bool: engine on
    we: Any  # engine speed
    pf: Any
    p_b: Any
    bits: Any
    p_em: Any
    brake: Any
    slip: Any


class BatteryStep(NamedTuple):
    """The SoC-dependent part of evaluate (``battery_step``)."""

    i: Any  # A
    r: Any  # Ω
    soc_n: Any  # next SoC
    bits: Any  # int: the SoC-dependent violation bits


class ChoiceState(NamedTuple):
    """What the choice of eq. 24 prices with: the state and the price."""

    s: Any  # SoC
    beta: Any  # equivalence factor
    dt: Any  # s
    cost: Any  # int: COST_*
    b: Any  # BatteryConsts at s


class ChoiceOptions(NamedTuple):
    """How ``_choose`` runs (see there): typed bool / int64 fields, never literals."""

    use_sv: Any  # bool: leave out candidates with a SoC-independent violation
    track: Any  # bool: compute the β interval of the choice
    rb: Any  # the row's (min P_b, max P_b, max |P_f|)
    hint: Any  # int64: a position to price first, -1 for none


class Choice(NamedTuple):
    """``_choose``'s result."""

    pos: Any  # int: position of the choice, -1 if none is feasible
    soc_n: Any
    i: Any
    r: Any
    lo: Any  # the β interval over which it holds (track)
    hi: Any


class FeedbackGains(NamedTuple):
    """The SoC feedback law's constants (``feedback.feedback_beta``; its SoC reference per
    sample is an array of its own)."""

    kp: Any
    kinetic_soc_per_v2: Any
    beta_min: Any
    beta_max: Any
