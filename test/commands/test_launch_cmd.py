"""``hev-ecms launch``'s exit code and last line from the recording it wrote, with the launcher
replaced by a stand-in that writes the recording (no processes): a recording with no simulated
sample is a failed run (exit 1, one FAILED line), a complete one exit 0."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from hev_ecms_ros import codec, recording, topics
from hev_ecms_ros.bag.typesupport import qos_for_topic, serialize
from hev_ecms_ros.bag.writer import BagWriter
from hev_ecms_ros.cli import main

T0_NS = 1_700_000_000 * 10**9


def _status(node: str, values: dict[str, str]) -> Any:
    """A /diagnostics message of one node's status with ``values``."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    st = DiagnosticStatus(name=node, message="ok", hardware_id="hev_ecms_ros")
    st.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    return DiagnosticArray(status=[st])


def _recording(
    path: Path, samples: int, skipped: int = 0, diagnostics: dict[str, dict[str, str]] | None = None
) -> Path:
    """Every topic the graph records; ``skipped`` SKIPPED demands (each acknowledged by the
    plant with a battery and a fuel message), then ``samples`` simulated ones each with its
    split, gear, battery, fuel and β; then one /diagnostics status per node of
    ``diagnostics`` (node -> key -> value). Each demand's distance is the road travelled at its
    5 m/s from the first simulated sample, as the history node publishes it."""
    from std_msgs.msg import Float64

    with BagWriter(path) as w:
        for t in recording.READ_TOPICS:
            w.add_topic(t.name, t.type, qos_for_topic(t))
        for k in range(skipped + samples):
            ns, log = T0_NS + k * 10**9, T0_NS + k * 10**9 + 1000
            q = 16 if k < skipped else 0  # Quality.SKIPPED
            travelled = 5.0 * max(k - skipped, 0)  # m, at 5 m/s from the first simulated one
            values = [ns * 1e-9, 5.0, 0.0, 0.0, q, travelled]
            demand = codec.pack_sample(values, codec.DEMAND_COLUMNS)
            w.write(topics.DEMAND.name, serialize(demand), log)
            battery = codec.pack_battery(ns, 0.7, 240.0, -2.0, 6.0)
            fuel = codec.pack_sample([ns * 1e-9, 0.001, 0.001 * k, 0.7], codec.FUEL_COLUMNS)
            if k < skipped:
                w.write(topics.BATTERY.name, serialize(battery), log + 3)
                w.write(topics.FUEL.name, serialize(fuel), log + 4)
                continue
            w.write(topics.BETA.name, serialize(Float64(data=2.5)), log + 1)
            split = codec.TorqueSplit(ns, 1.0, 100.0, 100.0, 10.0, -1.0)
            w.write(topics.GEAR.name, serialize(codec.pack_gear(split)), log + 2)
            w.write(topics.TORQUE_SPLIT.name, serialize(codec.pack_torque_split(split)), log + 2)
            w.write(topics.BATTERY.name, serialize(battery), log + 3)
            w.write(topics.FUEL.name, serialize(fuel), log + 4)
        end = T0_NS + (skipped + samples) * 10**9
        for node, values in (diagnostics or {}).items():
            w.write(topics.DIAGNOSTICS.name, serialize(_status(node, values)), end)
    return path


def _launch_writing(monkeypatch: pytest.MonkeyPatch, rec: Path, **kw: Any) -> None:
    """The launcher replaced: every node exits 0 and the recording holds what ``kw`` says."""

    def fake_launch(options: Any, on_finished: Any = None) -> Any:
        _recording(Path(options.record), **kw)
        result = SimpleNamespace(
            ok=True, bag=None, recording=Path(options.record), domain_id=0, namespace="",
            log_dir=rec.parent / "logs", wall_time_s=1.0, escalations={}, failure=None,
            returncodes={"history_node": 0, "recorder_node": 0}, composed=(),
        )  # fmt: skip
        on_finished(result)
        return result

    monkeypatch.setattr("hev_ecms_ros.launcher.launch", fake_launch)


def _run(rec: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, list[str]]:
    code = main(["launch", "--live", "--record", str(rec)])
    return code, capsys.readouterr().out.strip().splitlines()


@pytest.mark.parametrize(
    ("skipped", "says"),
    [(0, "0 simulated samples: "), (3, "0 simulated samples, 3 skipped by the history node")],
)
def test_a_recording_without_a_simulated_sample_fails(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    skipped: int,
    says: str,
) -> None:
    """No GNSS at all (a live run nothing fed), or every sample skipped."""
    rec = tmp_path / "rec"
    _launch_writing(monkeypatch, rec, samples=0, skipped=skipped)
    code, lines = _run(rec, capsys)
    assert code == 1
    assert any(line.startswith("samples:") for line in lines)  # the summary is still printed
    assert lines[-1].startswith(f"FAILED:     the recording has {says}")
    assert sum(line.startswith("FAILED:") for line in lines) == 1
    assert not any("INCOMPLETE" in line for line in lines)  # every message of it is there


def test_a_complete_recording_exits_0(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = tmp_path / "rec"
    _launch_writing(monkeypatch, rec, samples=3)
    code, lines = _run(rec, capsys)
    assert code == 0, lines
    assert not any(line.startswith("FAILED:") for line in lines)


@pytest.mark.parametrize(
    ("strategy", "ecms_got", "says"),
    [
        ("lookahead", "1500.0", "r.csv, 1.50 km (drive 2.00 km; past 1.50 km the level road)"),
        ("lookahead", None, "r.csv: not received by ecms_node (none in its /diagnostics)"),
        ("aecms", None, None),
    ],
)
def test_the_route_preview_line_against_the_recorded_drive(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    strategy: str,
    ecms_got: str | None,
    says: str | None,
) -> None:
    """401 recorded samples 1 s apart at 5 m/s travel 400 s x 5 m/s = 2000 m (the first sample
    is the start): the 1500 m preview the ecms node reports it planned over leaves the last
    500 m on the level road; a preview the replay published but the ecms node never got is
    said so; a strategy that plans over no preview gets no such line, but the line simulate
    prints for a route it does not use."""
    rec = tmp_path / "rec"
    route = tmp_path / "r.csv"
    diagnostics = {"replay_node": {"route_preview": f"{route}: 1500.0 m"}}
    if ecms_got is not None:
        diagnostics["ecms_node"] = {"route_preview_m": ecms_got}
    _launch_writing(monkeypatch, rec, samples=401, diagnostics=diagnostics)
    argv = ["launch", "--bag", str(tmp_path / "b"), "--record", str(rec), "--route", str(route)]
    assert main([*argv, "--strategy", strategy]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    found = [x for x in lines if x.startswith("route preview:")]
    assert found == ([] if says is None else [f"route preview: {tmp_path}/{says}"]), lines
    # a strategy that plans over no preview: the route is said unused, as simulate says it
    unused = [x for x in lines if x.startswith("route_preview:")]
    assert unused == (
        [] if says else [f"route_preview: unused ({strategy} plans over no route preview)"]
    )
    assert any(x.startswith("samples:       401 (400 s, 2.005 km)") for x in lines)
