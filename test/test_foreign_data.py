"""graph.PublisherTally: a topic this graph publishes once (graph.PRODUCER) from a second
publisher is a foreign graph's data. Hand cases (the two-graph timings of docs/reliability.md)
and a hypothesis property against the first publisher of each topic in the message list."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from hev_ecms_ros.graph import FOREIGN_DATA, PRODUCER, ForeignData, PublisherTally

OURS, THEIRS = bytes(range(16)), bytes(range(1, 17))
BETA = "/car1/hev/beta"


def _tally() -> PublisherTally:
    return PublisherTally({BETA: PRODUCER["hev/beta"], "/car1/hev/battery": "plant_node"})


def test_one_publisher_is_never_foreign() -> None:
    t = _tally()
    assert all(t.seen(BETA, OURS, k) is None for k in range(1000))


def test_a_latched_foreign_message_first_is_found_at_our_first() -> None:
    # the foreign graph's latched beta came before ours; it has left: found at our first beta
    t = _tally()
    assert t.seen(BETA, THEIRS, 10) is None
    found = t.seen(BETA, OURS, 86_400_500_000_000)
    assert found == ForeignData(BETA, "ecms_node", 86_400_500_000_000, OURS, THEIRS)
    text = found.describe()
    assert text.startswith(f"{FOREIGN_DATA} {BETA} at 1970-01-02T00:00:00.500+00:00 (received)")
    assert "a topic this graph publishes once (ecms_node)" in text and OURS.hex() in text


def test_topics_without_a_single_producer_are_not_checked() -> None:
    # /diagnostics (every node publishes it) and a topic whose producer is not started here
    t = _tally()
    assert t.seen("/car1/diagnostics", OURS, 1) is None
    assert t.seen("/car1/diagnostics", THEIRS, 2) is None
    assert t.seen("/car1/gnss/fix", OURS, 1) is None
    assert t.seen("/car1/gnss/fix", THEIRS, 2) is None
    # each topic has its own first publisher
    assert t.seen("/car1/hev/battery", THEIRS, 3) is None
    assert t.seen(BETA, OURS, 4) is None


@given(
    st.lists(
        st.tuples(st.sampled_from([BETA, "/car1/hev/battery", "/other"]), st.integers(0, 3)),
        max_size=60,
    )
)
def test_foreign_exactly_when_a_topic_had_another_publisher_before(
    msgs: list[tuple[str, int]],
) -> None:
    t = _tally()
    for i, (topic, who) in enumerate(msgs):
        first = next(w for tp, w in msgs if tp == topic)  # the topic's first publisher
        found = t.seen(topic, bytes([who]) * 16, i)
        assert (found is not None) == (topic != "/other" and who != first)
