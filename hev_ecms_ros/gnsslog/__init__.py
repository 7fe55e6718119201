"""GNSS logs of real drives (GPX, NMEA 0183, FIT, TCX, CSV) read into one named track, and the
drive a receiver driver would have published from it (``hev-ecms import``).

ROS-free and independent of the numerical core: one reader per format
(:mod:`~hev_ecms_ros.gnsslog.readers`) gives a :class:`GnssTrack`; :func:`build_drive` turns it
into an :class:`ImportedDrive` (speeds, velocities, logger gaps that hide a stop filled in,
dropouts left as gaps) with the :class:`ImportSummary` the command prints. Every problem with a
file is a ``ValueError`` naming the file, the line (or record, or time) and the rule.
"""

from hev_ecms_ros.gnsslog.drive import (
    Dropout,
    ImportedDrive,
    ImportRules,
    ImportSummary,
    Stop,
    build_drive,
)
from hev_ecms_ros.gnsslog.readers import FORMATS, read_log
from hev_ecms_ros.gnsslog.track import GnssTrack, HeightReference, TrackBuilder

__all__ = [
    "FORMATS",
    "Dropout",
    "GnssTrack",
    "HeightReference",
    "ImportRules",
    "ImportSummary",
    "ImportedDrive",
    "Stop",
    "TrackBuilder",
    "build_drive",
    "read_log",
]
