"""The sweep's record store: ``DIR/cells.jsonl``, one JSON line per finished cell.

A line is appended (flushed and fsynced) as soon as a cell returns, so a crash loses at most the
cells that were running. A cell's traceback goes to ``DIR/errors/<key>.txt``. Reading takes the
last line of every key (a failed cell that a re-run retried is superseded by the new record);
a torn last line (a crash while writing it) is skipped and its cell runs again. One sweep at a
time writes a directory (an exclusive lock on ``DIR/.sweep.lock``).
"""

from __future__ import annotations

import fcntl
import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

RECORDS = "cells.jsonl"
ERRORS = "errors"


class CellStore:
    def __init__(self, out: str | Path) -> None:
        self.out = Path(out)
        self.path = self.out / RECORDS
        self.skipped_lines = 0  # unreadable lines met by the last load()

    @contextmanager
    def lock(self) -> Iterator[None]:
        """Hold the directory for this sweep; ValueError if another sweep holds it."""
        self.out.mkdir(parents=True, exist_ok=True)
        with open(self.out / ".sweep.lock", "w", encoding="utf-8") as fh:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise ValueError(f"{self.out}: another sweep is writing this directory") from None
            try:
                yield
            finally:
                fcntl.flock(fh, fcntl.LOCK_UN)

    def load(self) -> dict[str, dict[str, Any]]:
        """key -> the last record of that key."""
        self.skipped_lines = 0
        out: dict[str, dict[str, Any]] = {}
        if not self.path.is_file():
            return out
        with self.path.open(encoding="utf-8") as fh:
            for line in fh:
                try:
                    rec = json.loads(line)
                except json.JSONDecodeError:
                    self.skipped_lines += 1
                    continue
                if isinstance(rec, dict) and isinstance(rec.get("key"), str):
                    out[rec["key"]] = rec
                else:
                    self.skipped_lines += 1
        return out

    def append(self, record: dict[str, Any]) -> dict[str, Any]:
        """Write ``record`` (its traceback to the side file) and make it durable; return it
        as stored (``traceback_file`` instead of the traceback)."""
        rec = dict(record)
        tb = rec.pop("traceback", "")
        if rec.get("status") == "failed" and tb:
            errors = self.out / ERRORS
            errors.mkdir(parents=True, exist_ok=True)
            (errors / f"{rec['key']}.txt").write_text(tb, encoding="utf-8")
            rec["traceback_file"] = f"{ERRORS}/{rec['key']}.txt"
        line = json.dumps(rec, sort_keys=True, allow_nan=True)
        self.out.mkdir(parents=True, exist_ok=True)
        with self.path.open("a", encoding="utf-8") as fh:
            if fh.tell() > 0 and not self._ends_with_newline():
                fh.write("\n")  # after a torn line: start a fresh one
            fh.write(line + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        return rec

    def _ends_with_newline(self) -> bool:
        with self.path.open("rb") as fh:
            fh.seek(-1, os.SEEK_END)
            return fh.read(1) == b"\n"
