"""Backward powertrain model of the parallel HEV (paper section 3, eq. 11-20).

Public API: :class:`Powertrain` (``demand``, ``demand_sample``, ``evaluate``,
``motor_torque_limits``, ``fuel_coefficients``; its ``engine`` and ``motor`` components), its
:class:`Demand` / :class:`SampleDemand` / :class:`StepResult` / :class:`Violation`, and the
parameters :class:`VehicleParams` loaded by :func:`load_vehicle_params` from
``config/vehicle.yaml``.
"""

from __future__ import annotations

from hev_ecms_ros.core.powertrain.battery import BatteryParams
from hev_ecms_ros.core.powertrain.engine import Engine, EngineParams
from hev_ecms_ros.core.powertrain.motor import Motor, MotorParams
from hev_ecms_ros.core.powertrain.params import (
    VehicleParams,
    load_vehicle_params,
    parse_vehicle_params,
)
from hev_ecms_ros.core.powertrain.powertrain import (
    Demand,
    Powertrain,
    SampleDemand,
    StepResult,
    Violation,
)
from hev_ecms_ros.core.powertrain.transmission import TransmissionParams
from hev_ecms_ros.core.powertrain.vehicle import (
    BodyParams,
    MassBuildUp,
    road_load_force,
    total_mass,
)

__all__ = [
    "BatteryParams",
    "BodyParams",
    "Demand",
    "Engine",
    "EngineParams",
    "MassBuildUp",
    "Motor",
    "MotorParams",
    "Powertrain",
    "SampleDemand",
    "StepResult",
    "TransmissionParams",
    "VehicleParams",
    "Violation",
    "load_vehicle_params",
    "parse_vehicle_params",
    "road_load_force",
    "total_mass",
]
