"""`hev-ecms` command line: one subcommand per module in ``hev_ecms_ros.commands``.

Each command module exposes ``register(subparsers)`` which adds its parser(s) and sets
``func`` (called with the parsed namespace, returning an exit code). Modules import their heavy
dependencies (matplotlib, rclpy) inside the command functions so that ``hev-ecms --help`` is fast
and the core commands work without ROS.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys

COMMAND_MODULES = [
    "hev_ecms_ros.commands.demo",  # demo
    "hev_ecms_ros.commands.cycles_cmd",  # cycles
    "hev_ecms_ros.commands.simulate",  # simulate, report
    "hev_ecms_ros.commands.evaluate",  # evaluate
    "hev_ecms_ros.commands.sweep",  # sweep
    "hev_ecms_ros.commands.study",  # study compression
    "hev_ecms_ros.commands.bags",  # make-bags, bag-info, bag-repair
    "hev_ecms_ros.commands.gnss_import",  # import
    "hev_ecms_ros.commands.echo",  # echo
    "hev_ecms_ros.commands.launch",  # launch
    "hev_ecms_ros.commands.play_nmea",  # play-nmea
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hev-ecms",
        description="Driving-cycle prediction and predictive ECMS for parallel HEVs.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # command not built yet
                continue
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as exc:
        print(f"hev-ecms {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # the reader of stdout is gone (`hev-ecms echo ... | head`): nothing more to say, and
        # the interpreter's final flush must not raise again on the closed pipe
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + signal.SIGPIPE  # as a shell shows a process killed by SIGPIPE
    except OSError as exc:
        # a path the system refused (an output directory that is a file, no permission, a full
        # disk): the path and the system's reason, not a traceback
        print(f"hev-ecms {args.command}: error: {_os_error(exc)}", file=sys.stderr)
        return 2


def _os_error(exc: OSError) -> str:
    """``PATH: REASON`` of an OSError (a file where a directory is to be made said so)."""
    if exc.filename is None:
        return str(exc)
    path = str(exc.filename)
    if isinstance(exc, FileExistsError) and not os.path.isdir(path):
        return f"{path}: a file exists there, not a directory (an output directory)"
    return f"{path}: {exc.strerror or exc}"


if __name__ == "__main__":
    sys.exit(main())
