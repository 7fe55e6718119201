"""Log times in sim time: the driving timeline of a graph run (recorder ``--sim-time-log``, the
Foxglove bridge).

A recorder normally logs a message at the wall time it arrived (``ros2 bag record``). In a
lock-step run the graph computes an 1800 s cycle in a few seconds, so the recording shows the
seconds it took to compute, not the drive. :class:`SimLogTime` gives each raw (CDR) message the
sim time it belongs to instead:

1. the message's own stamp when its type starts with a ``std_msgs/Header`` (NavSatFix,
   TwistStamped, JointState, BatteryState, DiagnosticArray) or a ``builtin_interfaces/Time``
   (rosgraph_msgs/Clock): read from the CDR bytes, no deserialization;
2. ``time_s`` of a one-sample Float64MultiArray whose dim label starts with ``time_s``
   (/hev/demand, /hev/fuel, /hev/gear: ``codec.pack_sample``), the stamp in float64 seconds
   (so within ~0.2 us of the header stamp it came from);
3. otherwise (std_msgs/Float64 /hev/beta, the /hev/history and /hev/predicted_cycle series):
   the newest sim time seen so far from 1. and 2. -- in lock-step the sample the message was
   computed for, since sample k+1 is played only after the plant reported sample k;
4. none before any sim time was seen (a zero stamp, a node's sim clock before its first
   /clock, counts as none): :meth:`SimLogTime.timed` holds such messages back and releases
   them at the first sim time (they came before the drive started); what is still held at the
   end is the caller's to write at its wall receive time (the recorder does).

Importing this module does not import rclpy (only :meth:`SimLogTime.log_time` on a type that
needs case 2 does).
"""

from __future__ import annotations

from typing import Generic, TypeVar

from hev_ecms_ros.codec import header_stamp_ns, ns_from_seconds

T = TypeVar("T")

STAMP_FIELD_TYPES = frozenset(
    {
        "std_msgs/Header",
        "std_msgs/msg/Header",
        "builtin_interfaces/Time",
        "builtin_interfaces/msg/Time",
    }
)
SAMPLE_ARRAY_TYPE = "std_msgs/msg/Float64MultiArray"


def starts_with_stamp(type_name: str) -> bool:
    """True when the first field of ``type_name`` is a Header or a Time (case 1)."""
    from hev_ecms_ros.topics import msg_class

    fields = msg_class(type_name).get_fields_and_field_types()
    first = next(iter(fields.values()), "")
    return first in STAMP_FIELD_TYPES


def sample_time_s(cdr: bytes) -> float | None:
    """``time_s`` of a one-sample Float64MultiArray (case 2), else None."""
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray

    try:
        msg = deserialize_message(bytes(cdr), Float64MultiArray)
    except Exception:  # not decodable as this type: no sim time from it
        return None
    dims = list(msg.layout.dim)
    if len(dims) != 1 or not dims[0].label.split(",")[0] == "time_s" or not len(msg.data):
        return None
    return float(msg.data[0])


class SimLogTime(Generic[T]):
    """Sim-time log times of one process's incoming messages (see the module docstring)."""

    def __init__(self) -> None:
        self.newest_ns: int | None = None
        self.pending: list[T] = []  # messages held back before the first sim time
        self._stamped: dict[str, bool] = {}

    def timed(
        self, type_name: str, cdr: bytes, item: T, *, own_time: bool = True
    ) -> list[tuple[int, T]]:
        """``[(log time ns, item)]`` to write now: ``item`` (a message of ``type_name``), after
        the items held back until this first sim time; ``[]`` (item held) before it.
        ``own_time=False``: the message's own stamp is not sim time (``/rosout``: wall clock);
        it gets the newest sim time (rule 3)."""
        t = self.log_time(type_name, cdr) if own_time else self.newest_ns
        if t is None:
            self.pending.append(item)
            return []
        out = [(t, p) for p in self.pending]
        self.pending.clear()
        out.append((t, item))
        return out

    def log_time(self, type_name: str, cdr: bytes) -> int | None:
        """The sim log time (ns) of a message of ``type_name``; None before any sim time."""
        stamped = self._stamped.get(type_name)
        if stamped is None:
            stamped = self._stamped[type_name] = starts_with_stamp(type_name)
        own: int | None = None
        if stamped:
            own = header_stamp_ns(cdr)
        elif type_name == SAMPLE_ARRAY_TYPE:
            t = sample_time_s(cdr)
            own = None if t is None else ns_from_seconds(t)
        if own:  # a zero stamp is a node's clock before the first /clock: no sim time
            if self.newest_ns is None or own > self.newest_ns:
                self.newest_ns = own
            return own
        return self.newest_ns
