"""The onboard step: what the vehicle does per sample, the same in ``run_scenario`` and the nodes.

Every rule of the onboard loop exists here once; ``strategies.predictive`` (offline) and the
history, predictor, ecms and plant nodes (online) call these pieces. A node imports the core only
through this package: each has one step object built from the config files
(``from_config``) that takes plain values and returns what to publish.

Ordering rule, for sample k (drive time k·dt, drive time counted from the first sample):

1. if k starts horizon j (``UpdateSchedule.update_index(k) == j``, i.e. k = j·H/dt): the history
   window of the samples *before* k (``OnboardHistory.window(k)``: the last history_factor·H s,
   time column [k·dt − 2H, k·dt) behind the prior) is predicted with seed ``base_seed + j``, and
   β̂ is updated from the prediction (``OnboardEms.update``);
2. β of sample k follows from β̂ and the SoC before it (``OnboardEms.beta_for``: the SoC
   feedback of the default ``predictive``; eq. 25's fixed β for ``predictive-paper``), sample k
   is split with it (``OnboardEms.split``, eq. 24) and applied by the plant;
3. sample k is appended to the history (``OnboardHistory.append``).

Online, the samples come from GNSS: :class:`StampPairer` pairs the fix and the velocity by
header stamp (integer nanoseconds) and :class:`GnssDemand` turns a pair into the per-sample
demand (speed, acceleration, slope), sample index and update index. The plant node pairs the
demand and the torque split with the same :class:`StampPairer`.

Modules: ``schedule`` (:class:`UpdateSchedule`, :class:`SampleGrid`, :class:`FixGrid`: GNSS
fixes of any rate onto the sample grid), ``pairing``
(:class:`StampPairer`), ``demand`` (:class:`GnssDemand`), ``history`` (:class:`OnboardHistory`;
the history node's :class:`GnssHistory`), ``predictor`` (the predictor node's and the strategy's
:class:`OnboardPredictor`), ``ems`` (:class:`OnboardEms`; the ecms node's
:class:`EmsSequencer`), ``plant`` (the plant node's :class:`OnboardPlant`), ``events``
(:class:`Rejected`, :class:`Fallback`: what a step could not use, and why; :class:`Skipped`: a
demand sample the history step skipped, which the ecms step does not split).
"""

from hev_ecms_ros.core.onboard.demand import (
    DemandSample,
    GnssDemand,
    SpeedMode,
    speed_from_velocity,
)
from hev_ecms_ros.core.onboard.ems import (
    ONBOARD_STRATEGIES,
    BetaUpdated,
    EmsEvent,
    EmsSequencer,
    OnboardEms,
    Split,
    TorqueSplit,
)
from hev_ecms_ros.core.onboard.events import Fallback, Rejected, Repaired, Skipped
from hev_ecms_ros.core.onboard.history import (
    Fix,
    GnssHistory,
    HistoryEvent,
    OnboardHistory,
    Velocity,
    Window,
)
from hev_ecms_ros.core.onboard.pairing import Drop, Paired, StampPairer
from hev_ecms_ros.core.onboard.plant import OnboardPlant, PlantEvent, PlantSample
from hev_ecms_ros.core.onboard.predictor import Forecast, OnboardPredictor
from hev_ecms_ros.core.onboard.quality import InputLimits, Quality
from hev_ecms_ros.core.onboard.schedule import (
    GRID_TOLERANCE,
    NS,
    FixGrid,
    GridRelease,
    SampleGrid,
    UpdateSchedule,
    grid_groups,
)

__all__ = [
    "GRID_TOLERANCE",
    "NS",
    "ONBOARD_STRATEGIES",
    "BetaUpdated",
    "DemandSample",
    "Drop",
    "EmsEvent",
    "EmsSequencer",
    "Fallback",
    "Fix",
    "FixGrid",
    "Forecast",
    "GnssDemand",
    "GnssHistory",
    "GridRelease",
    "HistoryEvent",
    "InputLimits",
    "OnboardEms",
    "OnboardHistory",
    "OnboardPlant",
    "OnboardPredictor",
    "Paired",
    "PlantEvent",
    "PlantSample",
    "Quality",
    "Rejected",
    "Repaired",
    "SampleGrid",
    "Skipped",
    "SpeedMode",
    "Split",
    "StampPairer",
    "TorqueSplit",
    "UpdateSchedule",
    "Velocity",
    "Window",
    "grid_groups",
    "speed_from_velocity",
]
