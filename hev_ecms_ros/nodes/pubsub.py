"""Publishers and subscriptions with the topic's type, relative name and QoS (from
hev_ecms_ros.topics), the message-info callback adapter both executors accept, waits on
matching and delivery, and :func:`take_queued` (every queued message of some subscriptions,
taken directly in arrival order: a node's detached subscriptions, the drain at a stop; a raw
subscription's message info there also holds the publisher's GID, :func:`take_serialized`).

Every endpoint logs an incompatible-QoS event (a peer that can never match, e.g. a reliable
subscription next to a best-effort publisher) instead of silently receiving nothing.

Every publisher made here is a :class:`GilFreePublisher`: it serializes the message while it
holds the GIL and hands the bytes to ``rcl_publish_serialized_message`` through ctypes, which
releases the GIL for the call. rclpy's own ``publish`` holds the GIL for the whole call, and a
publish towards a process that has just died can block in Fast DDS's shared-memory transport
for whole seconds (docs/reliability.md, "Stops: the campaign": measured, no other Python
thread ran during such a stall); with the GIL released, the process's signal thread can still
stop the node meanwhile (nodes/process.py, :class:`~hev_ecms_ros.nodes.process.StopGuard`)."""

from __future__ import annotations

import ctypes
import inspect
import time
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rclpy.duration import Duration
from rclpy.publisher import Publisher
from rclpy.serialization import serialize_message

from hev_ecms_ros import topics


def _incompatible_qos_logger(node: Any, topic: topics.Topic, side: str) -> Callable[[Any], None]:
    def on_incompatible(info: Any) -> None:
        node.get_logger().warning(
            f"{side} {topic.relative}: incompatible QoS with a peer (policy "
            f"{getattr(info, 'last_policy_kind', '?')}, {getattr(info, 'total_count', '?')} so far)"
        )

    return on_incompatible


class _Allocator(ctypes.Structure):  # rcutils_allocator_t
    _fields_ = [
        (name, ctypes.c_void_p)
        for name in ("allocate", "deallocate", "reallocate", "zero_allocate", "state")
    ]


class _SerializedMessage(ctypes.Structure):  # rcl_serialized_message_t (rcutils_uint8_array_t)
    _fields_ = [
        ("buffer", ctypes.c_char_p),  # set from ``bytes``: points at its data, no copy
        ("buffer_length", ctypes.c_size_t),
        ("buffer_capacity", ctypes.c_size_t),
        ("allocator", _Allocator),
    ]


class _ErrorString(ctypes.Structure):  # rcutils_error_string_t
    _fields_ = [("str", ctypes.c_char * 1024)]  # RCUTILS_ERROR_MESSAGE_MAX_LENGTH


_RCL: list[Any] = []  # librcl, as rclpy loaded it (once)


def _rcl() -> Any:
    if not _RCL:  # librcl is loaded already, by rclpy's extension (rclpy.publisher)
        with open("/proc/self/maps") as fh:
            paths = {line.split()[-1] for line in fh if line.rstrip().endswith("/librcl.so")}
        lib = ctypes.CDLL(paths.pop() if paths else "librcl.so")  # CDLL: the GIL released
        lib.rcl_publish_serialized_message.argtypes = [
            ctypes.c_void_p,
            ctypes.POINTER(_SerializedMessage),
            ctypes.c_void_p,
        ]
        lib.rcl_publish_serialized_message.restype = ctypes.c_int32
        rcutils = ctypes.CDLL(lib._name.replace("librcl.so", "librcutils.so"))
        rcutils.rcutils_get_error_string.restype = _ErrorString
        rcutils.rcutils_reset_error.restype = None
        _RCL.extend((lib, rcutils))
    return _RCL


class _TakeBuffer(ctypes.Structure):  # rcl_serialized_message_t whose buffer rcutils owns
    _fields_ = [
        ("buffer", ctypes.c_void_p),
        ("buffer_length", ctypes.c_size_t),
        ("buffer_capacity", ctypes.c_size_t),
        ("allocator", _Allocator),
    ]


GID_SIZE = 16  # RMW_GID_STORAGE_SIZE (rmw/types.h, Jazzy)


class _Gid(ctypes.Structure):  # rmw_gid_t
    _fields_ = [
        ("implementation_identifier", ctypes.c_char_p),
        ("data", ctypes.c_uint8 * GID_SIZE),
    ]


class _MessageInfo(ctypes.Structure):  # rmw_message_info_t (rmw/types.h, Jazzy)
    _fields_ = [
        ("source_timestamp", ctypes.c_int64),
        ("received_timestamp", ctypes.c_int64),
        ("publication_sequence_number", ctypes.c_uint64),
        ("reception_sequence_number", ctypes.c_uint64),
        ("publisher_gid", _Gid),
        ("from_intra_process", ctypes.c_bool),
    ]


RCL_RET_SUBSCRIPTION_TAKE_FAILED = 401  # rcl/types.h: nothing to take


_TAKE: list[Any] = []  # rcl_take_serialized_message and rcutils' array calls (set up once)


def _take_lib() -> Any:
    if not _TAKE:
        lib, rcutils = _rcl()
        take = lib.rcl_take_serialized_message
        take.argtypes = [
            ctypes.c_void_p,
            ctypes.POINTER(_TakeBuffer),
            ctypes.POINTER(_MessageInfo),
            ctypes.c_void_p,
        ]
        take.restype = ctypes.c_int32
        rcutils.rcutils_get_default_allocator.restype = _Allocator
        rcutils.rcutils_uint8_array_init.argtypes = [
            ctypes.POINTER(_TakeBuffer),
            ctypes.c_size_t,
            ctypes.POINTER(_Allocator),
        ]
        rcutils.rcutils_uint8_array_init.restype = ctypes.c_int32
        rcutils.rcutils_uint8_array_fini.argtypes = [ctypes.POINTER(_TakeBuffer)]
        rcutils.rcutils_uint8_array_fini.restype = ctypes.c_int32
        _TAKE.extend((take, rcutils))
    return _TAKE


class SerializedTake:
    """Takes the serialized messages of raw subscriptions with ``rcl_take_serialized_message``
    (through ctypes, the GIL released for the call), one reused buffer (resized by the
    middleware as needed; freed by :meth:`close`). The message info is rclpy's
    (``source_timestamp``, ``received_timestamp``, ``publication_sequence_number``,
    ``reception_sequence_number``) plus ``publisher_gid``: the 16 bytes of the sending
    publisher's GID, as ``Node.get_publishers_info_by_topic`` lists it (``endpoint_gid``),
    which rclpy's own take (rclpy 7.1) leaves out. Same cost per message as rclpy's take
    (docs/reliability.md, "Foreign data")."""

    def __init__(self) -> None:
        self._take, self._rcutils = _take_lib()
        self._buf = _TakeBuffer()
        self._info = _MessageInfo()
        self._buf_ref, self._info_ref = ctypes.byref(self._buf), ctypes.byref(self._info)
        self._gid_at = ctypes.addressof(self._info) + _MessageInfo.publisher_gid.offset
        self._gid_at += _Gid.data.offset
        allocator = self._rcutils.rcutils_get_default_allocator()
        if self._rcutils.rcutils_uint8_array_init(self._buf_ref, 0, allocator) != 0:
            raise MemoryError("rcutils_uint8_array_init failed")
        self._open = True

    def __call__(self, sub: Any) -> tuple[bytes, dict[str, Any]] | None:
        """The next message of raw subscription ``sub`` (CDR bytes, message info), or None
        when none is queued; RuntimeError naming rcl's error otherwise."""
        buf, info = self._buf, self._info
        with sub.handle:
            ret = self._take(sub.handle.pointer, self._buf_ref, self._info_ref, None)
        if ret != 0:
            text = self._rcutils.rcutils_get_error_string().str.decode(errors="replace")
            self._rcutils.rcutils_reset_error()
            if ret == RCL_RET_SUBSCRIPTION_TAKE_FAILED:
                return None
            raise RuntimeError(f"{sub.topic_name}: take failed (rcl {ret}): {text}")
        data = ctypes.string_at(buf.buffer, buf.buffer_length)
        return data, {
            "source_timestamp": info.source_timestamp,
            "received_timestamp": info.received_timestamp,
            "publication_sequence_number": info.publication_sequence_number,
            "reception_sequence_number": info.reception_sequence_number,
            "publisher_gid": ctypes.string_at(self._gid_at, GID_SIZE),
        }

    def close(self) -> None:
        if self._open:
            self._open = False
            self._rcutils.rcutils_uint8_array_fini(self._buf_ref)


class GilFreePublisher(Publisher):
    """rclpy's Publisher whose ``publish`` releases the GIL while the middleware sends (module
    docstring): the message (or serialized CDR ``bytes``) is serialized first, then published
    with ``rcl_publish_serialized_message``. Same errors as rclpy's: TypeError for a wrong
    message type, RuntimeError naming rcl's error otherwise."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        lib, self._rcutils = _rcl()
        self._send = lib.rcl_publish_serialized_message
        # one message struct per publisher: a node publishes from its executor thread only
        self._ser = _SerializedMessage()
        self._ser_ref = ctypes.byref(self._ser)
        self._msg_type: Any = self.msg_type

    def publish(self, msg: Any) -> None:
        if isinstance(msg, bytes):
            data = msg
        elif isinstance(msg, self._msg_type):
            data = serialize_message(msg)
        else:
            raise TypeError(f"Expected {self.msg_type}, got {type(msg)}")
        ser = self._ser
        ser.buffer = data  # ``data`` stays alive through the call
        ser.buffer_length = ser.buffer_capacity = len(data)
        with self.handle:
            ret = self._send(self.handle.pointer, self._ser_ref, None)
        if ret != 0:
            text = self._rcutils.rcutils_get_error_string().str.decode(errors="replace")
            self._rcutils.rcutils_reset_error()
            raise RuntimeError(f"{self.topic_name}: publish failed (rcl {ret}): {text}")


def create_publisher(node: Any, topic: topics.Topic) -> Any:
    """Publisher with the topic's message type, relative name and QoS (hev_ecms_ros.topics), a
    :class:`GilFreePublisher` (module docstring)."""
    from rclpy.event_handler import PublisherEventCallbacks

    events = PublisherEventCallbacks(
        incompatible_qos=_incompatible_qos_logger(node, topic, "publisher")
    )
    return node.create_publisher(
        topics.msg_class(topic.type),
        topic.relative,
        topics.qos_profile(topic),
        event_callbacks=events,
        publisher_class=GilFreePublisher,
    )


def create_subscription(
    node: Any,
    topic: topics.Topic,
    callback: Callable[..., None],
    *,
    raw: bool = False,
    qos: Any = None,
) -> Any:
    """Subscription with the topic's type and relative name; QoS ``qos`` (default the topic's
    reliable profile, :func:`topics.qos_profile`); ``raw=True`` delivers serialized CDR bytes.

    A ``callback(msg, info)`` (message-info form) is wrapped by :class:`MessageInfoCallback`,
    so it works under both executors ``process.make_executor`` may pick."""
    from rclpy.event_handler import SubscriptionEventCallbacks

    if _wants_message_info(callback):
        callback = MessageInfoCallback(callback)
    events = SubscriptionEventCallbacks(
        incompatible_qos=_incompatible_qos_logger(node, topic, "subscription")
    )
    return node.create_subscription(
        topics.msg_class(topic.type),
        topic.relative,
        callback,
        topics.qos_profile(topic) if qos is None else qos,
        raw=raw,
        event_callbacks=events,
    )


def _wants_message_info(callback: Callable[..., None]) -> bool:
    # rclpy's own test: a callback that cannot be called with the message alone gets the info.
    try:
        inspect.signature(callback).bind(None)
    except TypeError:
        return True
    return False


class MessageInfoCallback:
    """Adapter for a ``callback(msg, info)`` subscription callback.

    The SingleThreadedExecutor calls it as ``callback(msg, info)``; the Jazzy
    ``rclpy.experimental.EventsExecutor`` (rclpy 7.1.6) passes the ``(msg, info)`` tuple as one
    argument, which makes a plain two-argument callback fail inside the executor (SystemError).
    The adapter declares the two-parameter signature rclpy inspects and accepts both forms."""

    __signature__ = inspect.Signature(
        [
            inspect.Parameter("msg", inspect.Parameter.POSITIONAL_OR_KEYWORD),
            inspect.Parameter("info", inspect.Parameter.POSITIONAL_OR_KEYWORD),
        ]
    )

    def __init__(self, callback: Callable[[Any, Any], None]) -> None:
        self.callback = callback

    def __call__(self, *args: Any) -> None:
        if len(args) == 1:
            msg, info = args[0]
            self.callback(msg, info)
        else:
            self.callback(*args)


def wait_for_subscribers(
    node: Any, publishers: Sequence[Any], counts: Sequence[int] | int = 1, timeout_s: float = 30.0
) -> bool:
    """Spin ``node`` until each publisher has at least its count of matched subscriptions."""
    want = [counts] * len(publishers) if isinstance(counts, int) else list(counts)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if all(p.get_subscription_count() >= c for p, c in zip(publishers, want, strict=True)):
            return True
        rclpy.spin_once(node, timeout_sec=0.02)
    return False


def wait_for_acks(publishers: Sequence[Any], timeout_s: float = 2.0) -> bool:
    """Wait (at most ``timeout_s`` in all) until every reliable publisher's messages are
    acknowledged by its subscriptions; True when all were. All publishers are polled together:
    each waits for the middleware's next heartbeat/ack round, so waiting for them one after the
    other would add those rounds up."""
    pending = list(publishers)
    deadline = time.monotonic() + timeout_s
    step = Duration(nanoseconds=5_000_000)
    while pending and time.monotonic() < deadline:
        pending = [p for p in pending if not p.wait_for_all_acked(step)]
    return not pending


# Messages one take_queued call collects before it dispatches them (a bound on its memory and
# on how long it keeps sweeping while messages keep arriving)
TAKE_BATCH_MAX = 100000


def take_queued(subscriptions: Sequence[Any]) -> int:
    """Run the callback of every message queued on ``subscriptions``, taken from them directly
    (as rclpy's executors take one: ``handle.take_message``) until none is left; returns how
    many. The queues are swept until one sweep finds all of them empty, then everything taken
    is dispatched in the order it arrived (the middleware's receive timestamp), as the
    executor would have, one at a time: whatever arrives after that sweep arrived after every
    message taken, so successive calls keep the order too. (A subscription destroyed
    meanwhile is skipped.) Raw subscriptions are taken by :class:`SerializedTake`: their
    message info holds the publisher's GID too."""
    from rclpy.exceptions import InvalidHandle
    from rclpy.subscription import Subscription

    batch: list[tuple[int, int, Any, Any]] = []
    more = True
    taker: SerializedTake | None = None
    try:
        while more and len(batch) < TAKE_BATCH_MAX:
            more = False
            for sub in list(subscriptions):
                # an rcl subscription (its handle has the pointer): the take with the GID
                with_gid = sub.raw and hasattr(type(sub.handle), "pointer")
                if with_gid and taker is None:
                    taker = SerializedTake()
                while True:
                    try:
                        if with_gid and taker is not None:
                            got: Any = taker(sub)
                        else:
                            with sub.handle:
                                got = sub.handle.take_message(sub.msg_type, sub.raw)
                    except InvalidHandle:
                        break
                    if got is None:
                        break
                    more = True
                    info = got[1] if len(got) > 1 and isinstance(got[1], dict) else {}
                    batch.append((int(info.get("received_timestamp", 0)), len(batch), sub, got))
    finally:
        if taker is not None:
            taker.close()
    batch.sort(key=lambda b: (b[0], b[1]))  # per subscription its queue order when equal
    for _, _, sub, got in batch:
        if sub._callback_type is Subscription.CallbackType.MessageOnly:
            sub.callback(got[0])
        else:
            sub.callback(*got)
    return len(batch)
