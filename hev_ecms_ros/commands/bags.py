"""`hev-ecms make-bags`, `hev-ecms bag-info` and `hev-ecms bag-repair`.

make-bags writes one GNSS rosbag2 directory per cycle into ``--out`` (default ``bags/``):
``wltp3`` (WLTC class 3b), ``nedc``, ``jn1015``, ``scenario1``, ``scenario2`` (flat) and
``scenario1_closed``, ``scenario2_closed`` (closed road) (:mod:`hev_ecms_ros.bag.gnss` says what
they hold); bag-info prints a bag's topics, types, counts and duration in the layout of
``ros2 bag info`` (and says when the bag was not closed); bag-repair completes a bag whose
recorder was killed (:mod:`hev_ecms_ros.bag.repair`: in place, the original kept as ``.orig``,
or into ``--out``; exit 0 also when there is nothing to repair, 2 with one error line when the
path is not a bag it can repair).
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


def _cmd_bag_repair(args: argparse.Namespace) -> int:
    from hev_ecms_ros.bag.repair import repair_bag

    print(repair_bag(args.path, args.out).text())
    return 0


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "make-bags",
        help="write the GNSS rosbag2 bags of the standard cycles and the scenarios on every road",
    )
    p.add_argument("--out", default="bags", help="output directory (default bags/)")
    p.add_argument("--only", nargs="*", choices=BAG_NAMES, help="write only these bags")
    p.set_defaults(func=_cmd_make_bags)
    q = subparsers.add_parser("bag-info", help="topics, types, counts, duration of a bag")
    q.add_argument("path", help="rosbag2 directory or .mcap file")
    q.set_defaults(func=_cmd_bag_info)
    r = subparsers.add_parser(
        "bag-repair",
        help="complete a bag whose recorder was killed (summary, metadata.yaml)",
        description="Rewrite an unfinished rosbag2 MCAP bag (no summary: its writer was killed) "
        "with every complete message, its summary and metadata.yaml, so that rosbags and ros2 "
        "bag read it. In place the original file is kept as <name>.mcap.orig.",
    )
    r.add_argument("path", help="rosbag2 directory")
    r.add_argument("--out", help="write the repaired bag to this new directory instead")
    r.set_defaults(func=_cmd_bag_repair)
