"""Fixtures of the node tests: an rclpy context on the module's leased domain."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest


@pytest.fixture(scope="module")
def ctx(ros_domain: int) -> Iterator[Any]:
    """An rclpy Context of this process on the module's leased domain (shut down after)."""
    rclpy = pytest.importorskip("rclpy")
    from rclpy.context import Context

    c = Context()
    rclpy.init(context=c, domain_id=ros_domain)
    try:
        yield c
    finally:
        rclpy.try_shutdown(context=c)
