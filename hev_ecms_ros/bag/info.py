"""A text summary of a bag in the layout of ``ros2 bag info``; a bag that was not closed (see
``BagReader.problems``) gets ``Status:`` lines saying so and how to repair it."""

from __future__ import annotations

from hev_ecms_ros.bag.reader import BagReader


def _fmt_ns(ns: int) -> str:
    return f"{ns / 1e9:.9f}"


def info_text(reader: BagReader) -> str:
    """A text summary in the layout of ``ros2 bag info``."""
    size = sum(f.stat().st_size for f in reader.files)
    lines = [
        f"Files:             {', '.join(f.name for f in reader.files)}",
        f"Bag size:          {_human_size(size)}",
        "Storage id:        mcap",
        f"ROS Distro:        {(reader.metadata or {}).get('ros_distro', 'unknown')}",
        f"Duration:          {_fmt_ns(reader.duration_ns)}s",
        f"Start:             {_fmt_ns(reader.start_ns)} (ns {reader.start_ns})",
        f"End:               {_fmt_ns(reader.end_ns)} (ns {reader.end_ns})",
        f"Messages:          {reader.message_count}",
    ]
    problems = reader.problems()
    for k, line in enumerate(problems):
        lines.append(f"{'Status:            ' if k == 0 else ' ' * 19}{line}")
    if problems:
        bag_dir = reader.path if reader.path.is_dir() else reader.path.parent
        lines.append(f"{' ' * 19}`hev-ecms bag-repair {bag_dir}` rewrites it")
    first = True
    for t in reader.topics.values():
        label = "Topic information: " if first else "                   "
        first = False
        lines.append(
            f"{label}Topic: {t.name} | Type: {t.type} | Count: {t.message_count} | "
            f"Serialization Format: {t.serialization_format}"
        )
    if first:
        lines.append("Topic information: ")
    return "\n".join(lines)


def _human_size(n: int) -> str:
    x = float(n)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if x < 1024 or unit == "GiB":
            return f"{x:.1f} {unit}" if unit != "B" else f"{n} B"
        x /= 1024
    return f"{n} B"
