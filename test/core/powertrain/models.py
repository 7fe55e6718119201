"""The configured powertrain with the measured maps as its fuel and loss models."""

from __future__ import annotations

from dataclasses import replace

from hev_ecms_ros.core.powertrain import Powertrain


def with_maps(pt: Powertrain) -> Powertrain:
    """``pt``'s vehicle with ``engine.fuel_model = map`` and ``motor.loss_model = map``."""
    p = pt.params
    return Powertrain(
        replace(
            p,
            engine=replace(p.engine, fuel_model="map"),
            motor=replace(p.motor, loss_model="map"),
        )
    )
