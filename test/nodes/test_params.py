"""Parameter helpers of the nodes (hev_ecms_ros.nodes.params)."""

from __future__ import annotations

import pytest

pytest.importorskip("rclpy")


def test_handshake_topic_counts_parse_and_reject_bad_input() -> None:
    from hev_ecms_ros.nodes.params import InvalidParameter, parse_topic_counts

    assert parse_topic_counts("") == []
    assert parse_topic_counts("hev/demand:3, /clock:2") == [("hev/demand", 3), ("/clock", 2)]
    for bad in ("hev/demand", "/:3", ":3", "hev demand:3", "hev/demand:x", "hev/demand:-1"):
        with pytest.raises(InvalidParameter, match="wait_readers"):
            parse_topic_counts(bad)
