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


def with_kick_down_counting_motor(pt: Powertrain) -> Powertrain:
    """``pt``'s vehicle with ``transmission.kick_down_counts_motor = true``: the kick-down
    counts on engine + motor (the motor's share at soc_min), so a climb the engine alone
    delivers in a lower gear stays in the higher gear and needs the motor's assist."""
    p = pt.params
    return Powertrain(replace(p, transmission=replace(p.transmission, kick_down_counts_motor=True)))
