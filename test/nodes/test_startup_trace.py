"""The start-up trace of the node entry points (``HEV_ECMS_STARTUP_TRACE``): one line per phase
with an epoch time, nothing when the variable is unset."""

from __future__ import annotations

import time

import pytest

from hev_ecms_ros.nodes import entry


def test_trace_writes_one_line_per_phase_only_when_asked(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.delenv(entry.TRACE_ENV, raising=False)
    entry.trace("imported")
    assert capsys.readouterr().err == ""
    monkeypatch.setenv(entry.TRACE_ENV, "1")
    before = time.time()
    entry.trace("waiting", "hev/demand 0/1 publishers")
    entry.trace("ready")
    after = time.time()
    lines = capsys.readouterr().err.splitlines()
    assert [ln.split()[1] for ln in lines] == ["waiting", "ready"]
    assert lines[0].endswith(" hev/demand 0/1 publishers")
    assert all(before <= float(ln.split()[2]) <= after for ln in lines)


def test_the_process_start_is_before_now() -> None:
    start = entry._process_start_epoch()
    if start is None:  # not Linux
        pytest.skip("no /proc")
    # this test process was started before the test and less than a day ago (clock ticks)
    assert time.time() - 86400 < start <= time.time() + 0.02
