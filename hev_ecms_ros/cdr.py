"""Plain CDR (XCDR1, the ROS 2 wire encoding) read and written without rclpy: the per-sample
messages of the node graph go over the wire as bytes, with no message object built.

* :func:`header_stamp_ns`: the header stamp of serialized bytes, without deserializing;
* reading: :class:`CdrReader` and the readers of the standard types the nodes receive
  (:data:`CDR_READERS`: Float64MultiArray, JointState, NavSatFix, TwistStamped), each giving a
  record with the message's attributes, which ``codec``'s unpack functions read as they read a
  message object;
* writing: :class:`CdrWriter` (what ``codec``'s per-topic ``pack_*_cdr`` functions build on),
  std_msgs/Float64 and rosgraph_msgs/Clock.

The bytes are those rclpy's serializer gives for the same message (tested byte for byte,
hypothesis-generated values included): plain CDR, primitives aligned to their size relative to
the end of the 4-byte encapsulation header, strings with their NUL; the writer writes little
endian, the reader takes either byte order and returns None for any other encapsulation (the
caller deserializes then). rclpy-free, like ``codec``.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from typing import Any

NS_PER_S = 1_000_000_000


CDR_BYTE_ORDER = {b"\x00\x00": ">", b"\x00\x01": "<"}  # CDR big / little endian


def header_stamp_ns(cdr: bytes) -> int | None:
    """The header stamp (ns) of a serialized message whose first field is std_msgs/Header
    (NavSatFix, TwistStamped), read from the CDR bytes without deserializing the message:
    4-byte encapsulation, then stamp.sec (int32) and stamp.nanosec (uint32). None when the
    encapsulation is not plain CDR (the caller deserializes then)."""
    order = CDR_BYTE_ORDER.get(bytes(cdr[:2]))
    if order is None or len(cdr) < 12:
        return None
    sec, nanosec = struct.unpack_from(order + "iI", cdr, 4)
    return int(sec) * NS_PER_S + int(nanosec)


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------
class Fields:
    """A plain record with the attributes of a ROS message field (``msg.layout.dim[0].label``,
    ``msg.header.stamp.sec``, ...): what :func:`read_float64_multi_array` and
    :func:`read_joint_state` return, read by the same unpack functions as a message object."""

    def __init__(self, **fields: Any) -> None:
        self.__dict__.update(fields)


class CdrReader:
    """Plain CDR (XCDR1, the ROS 2 encoding) from the 4-byte encapsulation header on:
    primitives aligned to their size, relative to the end of that header."""

    __slots__ = ("data", "order", "pos")

    def __init__(self, data: bytes, order: str) -> None:
        self.data = data
        self.order = order
        self.pos = 4

    def _take(self, fmt: str, size: int, count: int = 1) -> tuple[Any, ...]:
        pos = 4 + (self.pos - 4 + size - 1) // size * size  # aligned
        end = pos + size * count
        if end > len(self.data):
            raise ValueError(f"serialized message truncated ({len(self.data)} bytes)")
        self.pos = end
        return struct.unpack_from(f"{self.order}{count}{fmt}", self.data, pos)

    def uint32(self) -> int:
        return int(self._take("I", 4)[0])

    def int32(self) -> int:
        return int(self._take("i", 4)[0])

    def string(self) -> str:
        n = self.uint32()  # length including the terminating NUL
        end = self.pos + n
        if n < 1 or end > len(self.data):
            raise ValueError(f"serialized message: bad string length {n}")
        raw = bytes(self.data[self.pos : end - 1])
        self.pos = end
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ValueError(f"serialized message: string is not UTF-8 ({exc})") from None

    def float64s(self) -> tuple[float, ...]:
        n = self.uint32()
        return self._take("d", 8, n) if n else ()

    def float64(self) -> float:
        return float(self._take("d", 8)[0])

    def header(self) -> Fields:
        sec = self.int32()
        stamp = Fields(sec=sec, nanosec=self.uint32())
        return Fields(stamp=stamp, frame_id=self.string())


def cdr_reader(cdr: bytes) -> CdrReader | None:
    order = CDR_BYTE_ORDER.get(bytes(cdr[:2]))
    return None if order is None else CdrReader(cdr, order)


def read_float64_multi_array(cdr: bytes) -> Any | None:
    """A serialized std_msgs/Float64MultiArray as a record with its fields (``layout.dim[i]``
    ``.label/.size/.stride``, ``layout.data_offset``, ``data``), for :func:`unpack_sample`
    and the functions built on it; None when the encapsulation is not plain CDR (the caller
    deserializes then). ValueError when the bytes end early."""
    r = cdr_reader(cdr)
    if r is None:
        return None
    dims = []
    for _ in range(r.uint32()):
        label = r.string()
        size = r.uint32()
        dims.append(Fields(label=label, size=size, stride=r.uint32()))
    layout = Fields(dim=dims, data_offset=r.uint32())
    return Fields(layout=layout, data=r.float64s())


def read_joint_state(cdr: bytes) -> Any | None:
    """A serialized sensor_msgs/JointState as a record with its fields (``header.stamp``
    ``.sec/.nanosec``, ``header.frame_id``, ``name``, ``position``, ``velocity``, ``effort``);
    None when the encapsulation is not plain CDR. ValueError when the bytes end early."""
    r = cdr_reader(cdr)
    if r is None:
        return None
    header = r.header()
    names = [r.string() for _ in range(r.uint32())]
    position = r.float64s()
    velocity = r.float64s()
    return Fields(
        header=header, name=names, position=position, velocity=velocity, effort=r.float64s()
    )


def read_nav_sat_fix(cdr: bytes) -> Any | None:
    """A serialized sensor_msgs/NavSatFix as a record with its fields (``header``, ``status``
    ``.status/.service``, ``latitude``, ``longitude``, ``altitude``, ``position_covariance``,
    ``position_covariance_type``); None when not plain CDR; ValueError when truncated."""
    r = cdr_reader(cdr)
    if r is None:
        return None
    header = r.header()
    fix_status = int(r._take("b", 1)[0])
    status = Fields(status=fix_status, service=int(r._take("H", 2)[0]))
    lat, lon, alt = r._take("d", 8, 3)
    covariance = r._take("d", 8, 9)
    return Fields(
        header=header,
        status=status,
        latitude=lat,
        longitude=lon,
        altitude=alt,
        position_covariance=covariance,
        position_covariance_type=int(r._take("B", 1)[0]),
    )


def read_twist_stamped(cdr: bytes) -> Any | None:
    """A serialized geometry_msgs/TwistStamped as a record (``header``, ``twist.linear``
    ``.x/.y/.z``, ``twist.angular``); None when not plain CDR; ValueError when truncated."""
    r = cdr_reader(cdr)
    if r is None:
        return None
    header = r.header()
    lx, ly, lz, ax, ay, az = r._take("d", 8, 6)
    twist = Fields(linear=Fields(x=lx, y=ly, z=lz), angular=Fields(x=ax, y=ay, z=az))
    return Fields(header=header, twist=twist)


# The readers above by message type (HevNode.unpack of a raw subscription).
CDR_READERS = {
    "std_msgs/msg/Float64MultiArray": read_float64_multi_array,
    "sensor_msgs/msg/JointState": read_joint_state,
    "sensor_msgs/msg/NavSatFix": read_nav_sat_fix,
    "geometry_msgs/msg/TwistStamped": read_twist_stamped,
}


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------
CDR_LE = b"\x00\x01\x00\x00"


class CdrWriter:
    __slots__ = ("buf",)

    def __init__(self) -> None:
        self.buf = bytearray(CDR_LE)

    def align(self, size: int) -> None:
        """Zero padding up to a multiple of ``size`` bytes after the encapsulation header."""
        pad = -(len(self.buf) - 4) % size
        if pad:
            self.buf += bytes(pad)

    def put(self, fmt: str, size: int, *values: Any) -> None:
        """``values`` packed by the struct format ``fmt`` (little-endian, no padding inside),
        aligned to ``size`` bytes (the size of its first primitive)."""
        self.align(size)
        self.buf += struct.pack("<" + fmt, *values)

    def uint32(self, x: int) -> None:
        self.put("I", 4, x)

    def string(self, text: str) -> None:
        raw = text.encode("utf-8")
        self.uint32(len(raw) + 1)
        self.buf += raw + b"\x00"

    def float64s(self, values: Sequence[float]) -> None:
        self.uint32(len(values))
        if values:
            self.put(f"{len(values)}d", 8, *values)

    def stamp(self, ns: int) -> None:
        sec, nanosec = divmod(int(ns), NS_PER_S)
        self.put("iI", 4, sec, nanosec)

    def header(self, ns: int, frame_id: str) -> None:
        self.stamp(ns)
        self.string(frame_id)


def float32_le(x: float) -> bytes:
    """``x`` as a little-endian float32 rounded to nearest, as the message's conversion does:
    a value beyond the float32 range becomes an infinity of its sign."""
    try:
        return struct.pack("<f", x)
    except OverflowError:
        return struct.pack("<f", math.copysign(math.inf, x))


def pack_float64_cdr(value: float) -> bytes:
    """std_msgs/Float64 ``data = value`` serialized (/hev/beta)."""
    w = CdrWriter()
    w.put("d", 8, float(value))
    return bytes(w.buf)


def pack_clock_cdr(ns: int) -> bytes:
    """rosgraph_msgs/Clock at ``ns`` serialized (``codec.pack_clock``'s message)."""
    w = CdrWriter()
    w.stamp(ns)
    return bytes(w.buf)
