"""`hev-ecms make-bags` and `hev-ecms bag-info`.

make-bags writes one GNSS rosbag2 directory per cycle into ``--out`` (default ``bags/``):
``wltp3`` (WLTC class 3b), ``nedc``, ``jn1015``, ``scenario1``, ``scenario2`` (flat) and
``scenario1_closed``, ``scenario2_closed`` (closed road) (:mod:`hev_ecms_ros.bag.gnss` says what
they hold); bag-info prints a bag's topics, types,
counts and duration in the layout of ``ros2 bag info``.
"""

from __future__ import annotations

import argparse
from typing import Any

from hev_ecms_ros.bag.gnss import BAG_NAMES


def _cmd_make_bags(args: argparse.Namespace) -> int:
    from hev_ecms_ros.bag.gnss import make_bags
    from hev_ecms_ros.bag.reader import BagReader

    names = tuple(args.only) if args.only else BAG_NAMES
    for path in make_bags(args.out, names):
        r = BagReader(path)
        size = sum(f.stat().st_size for f in r.files)
        secs = r.duration_ns / 1e9
        print(f"{path}: {r.message_count} messages, {secs:.0f} s, {size / 1024:.1f} KiB")
    return 0


def _cmd_bag_info(args: argparse.Namespace) -> int:
    from hev_ecms_ros.bag.info import info_text
    from hev_ecms_ros.bag.reader import BagReader

    print(info_text(BagReader(args.path)))
    return 0


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "make-bags",
        help="write the GNSS rosbag2 bags of the cycles and scenarios (flat and closed road)",
    )
    p.add_argument("--out", default="bags", help="output directory (default bags/)")
    p.add_argument("--only", nargs="*", choices=BAG_NAMES, help="write only these bags")
    p.set_defaults(func=_cmd_make_bags)
    q = subparsers.add_parser("bag-info", help="topics, types, counts, duration of a bag")
    q.add_argument("path", help="rosbag2 directory or .mcap file")
    q.set_defaults(func=_cmd_bag_info)
