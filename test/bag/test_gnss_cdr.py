"""The packed CDR of a GNSS sample (``bag.gnss.gnss_sample_cdr``, what ``hev-ecms import``
writes) is byte for byte what the message-definition serializer gives for the same
NavSatFix/TwistStamped (``gnss_sample_messages`` + ``typesupport.serialize``), and rclpy reads
it back to the same values."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("rclpy")

finite = st.floats(-1e6, 1e6, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(
    ns=st.integers(0, (2**31 - 1) * 10**9),  # builtin_interfaces/Time: int32 seconds
    lat=st.floats(-90, 90),
    lon=st.floats(-180, 180),
    alt=st.one_of(finite, st.just(math.nan)),
    east=finite,
    north=finite,
    up=finite,
    status=st.sampled_from([-1, 0, 1, 2]),
)
def test_packed_cdr_equals_the_serialized_messages(
    ns: int,
    lat: float,
    lon: float,
    alt: float,
    east: float,
    north: float,
    up: float,
    status: int,
) -> None:
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import NavSatFix

    from hev_ecms_ros.bag.gnss import gnss_sample_cdr, gnss_sample_messages
    from hev_ecms_ros.bag.typesupport import serialize

    args = (ns, lat, lon, alt, east, north, up, status)
    fix, vel = gnss_sample_messages(*args)
    packed_fix, packed_vel = gnss_sample_cdr(*args)
    assert packed_fix == serialize(fix)
    assert packed_vel == serialize(vel)
    back = deserialize_message(packed_fix, NavSatFix)
    assert (back.latitude, back.longitude, back.status.status) == (lat, lon, status)


def test_a_stamp_beyond_int32_seconds_is_a_clear_error() -> None:
    from hev_ecms_ros.bag.gnss import gnss_sample_cdr

    with pytest.raises(ValueError, match="int32 seconds"):
        gnss_sample_cdr(2**31 * 10**9, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
