"""Reading a graph recording (hev_ecms_ros.recording) and its results (core.report).

The recording is made here with the bag writer from hand-chosen values (what the graph would have
published for 4 samples, H = 2 s), so every figure of the summary and of the tables is known.
"""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from hev_ecms_ros import codec, recording, topics
from hev_ecms_ros.bag.typesupport import qos_for_topic, serialize
from hev_ecms_ros.bag.writer import BagWriter

T0_NS = 1_700_000_000 * 10**9
SPEED = [0.0, 2.0, 4.0, 4.0]  # m/s
SOC = [0.70, 0.69, 0.68, 0.685]
FUEL = [0.0, 0.001, 0.003, 0.004]  # kg, cumulative
MOTOR = [0.0, -1.0, -2.0, -3.0]  # N·m
BETA = [2.5, 2.6, 2.75, 2.8]  # published with each split; updates at drive time 0 and 2 s
# m along the road of each demand (its distance_m): 0 + 2 and 2 + 4 m, then the road of a
# dropout of the history step's (40 m, not simulated) and the last sample's 4 m
TRAVELLED = [0.0, 2.0, 6.0, 50.0]


def _write(
    path: Path,
    skip_split: int | None = None,
    columns: tuple[str, ...] = codec.DEMAND_COLUMNS,
    namespace: str = "",
    resent: int | None = None,
    history_origin: bool = True,
    first_window: bool = True,
    ecms_reports: bool = False,
    plant_shortfalls: int | None = None,
) -> Path:
    """``columns``: the demand layout (the current one, or DEMAND_COLUMNS_V1 of an earlier
    recording); ``namespace``: the topics under it; ``resent``: sample answered twice (a
    re-sent sample: every per-sample message again); ``history_origin=False``: the history
    windows without their time origin (two dims, recordings of earlier versions);
    ``first_window=False``: no window for update 0 (a history that cannot fill one: β̂ kept);
    ``ecms_reports``: the ecms node's /diagnostics status at each update (its index and drive
    time), each published again by its heartbeat; ``plant_shortfalls``: the plant node's last
    /diagnostics status with that many samples short of the demand."""
    from std_msgs.msg import Float64

    from hev_ecms_ros.core.cycles import DriveCycle

    with BagWriter(path) as w:
        for t in recording.READ_TOPICS:
            w.add_topic(namespace + t.name, t.type, qos_for_topic(t))
        log = T0_NS
        for k, v in enumerate(SPEED):
            ns = T0_NS + k * 10**9
            if ecms_reports and k % 2 == 0:
                report = _ecms_status(k // 2, float(k))
                for d in range(2):  # the update's status, then the heartbeat's (the same)
                    w.write(namespace + topics.DIAGNOSTICS.name, serialize(report), log + d)
            if k % 2 == 0 and (first_window or k > 0):
                # the window before update k/2: [k - 2, k) in drive time
                cycle = DriveCycle("w", np.arange(k - 2.0, k), np.ones(2), np.zeros(2))
                if history_origin:
                    history = codec.pack_cycle(cycle, T0_NS)
                else:
                    rows = [cycle.time, cycle.speed, cycle.accel, cycle.slope]
                    history = codec.pack_series(np.column_stack(rows))
                w.write(namespace + topics.HISTORY.name, serialize(history), log)
            for _ in range(2 if k == resent else 1):
                values = [ns * 1e-9, v, 0.0, 0.0, 0.0, TRAVELLED[k]][: len(columns)]
                demand = codec.pack_sample(values, columns)
                w.write(namespace + topics.DEMAND.name, serialize(demand), log + 2)
                if k != skip_split:
                    beta = serialize(Float64(data=BETA[k]))
                    w.write(namespace + topics.BETA.name, beta, log + 2)
                    split = codec.TorqueSplit(ns, 1.0 + k, 100.0, 100.0, 10.0 * k, MOTOR[k])
                    gear = serialize(codec.pack_gear(split))
                    w.write(namespace + topics.GEAR.name, gear, log + 3)
                    msg = serialize(codec.pack_torque_split(split))
                    w.write(namespace + topics.TORQUE_SPLIT.name, msg, log + 3)
                battery = codec.pack_battery(ns, SOC[k], 240.0 + k, -2.0 * k, 6.0)
                w.write(namespace + topics.BATTERY.name, serialize(battery), log + 4)
                fuel = [ns * 1e-9, 0.001, FUEL[k], SOC[k]]
                state = codec.pack_sample(fuel, codec.FUEL_COLUMNS)
                w.write(namespace + topics.FUEL.name, serialize(state), log + 5)
                log += 10
        if plant_shortfalls is not None:
            w.write(topics.DIAGNOSTICS.name, serialize(_plant_status(plant_shortfalls)), log)
    return path


def _plant_status(shortfalls: int) -> object:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    values = {"samples": len(SPEED), "shortfalls": shortfalls}
    st = DiagnosticStatus(name="plant_node", message="ok", hardware_id="hev_ecms_ros")
    st.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
    return DiagnosticArray(status=[st])


def _ecms_status(update: int, time_s: float) -> object:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    values = {"beta_updates": update + 1, "update_index": update, "update_time_s": time_s}
    st = DiagnosticStatus(name="ecms_node", message="ok", hardware_id="hev_ecms_ros")
    st.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
    return DiagnosticArray(status=[st])


def test_a_kept_update_without_a_window_is_counted_as_offline(tmp_path: Path) -> None:
    """Update 0 without a history window (H > 900 s: the prior cannot fill 2H s, β̂ kept, one
    entry of the offline β log): the summary counts the ecms node's updates (its /diagnostics
    report at each), 2 here, not the windows (1); a recording without those reports (an
    earlier version) has only its windows."""
    run = recording.read_recording(_write(tmp_path / "rec", first_window=False, ecms_reports=True))
    np.testing.assert_array_equal(run.update_time, [0.0, 2.0])
    s = recording.summary(run, initial_soc=0.7, fuel_density=750.0)
    assert s.beta_updates == 2 and s.beta == (2.5, 2.75) and s.update_time_s == (0.0, 2.0)
    text = recording.format_summary(s, "t")
    assert "beta updates:  2 (beta at each update sample)" in text
    assert "  0: t =      0 s  beta = 2.50000" in text
    ref = recording.summary(recording.read_recording(_write(tmp_path / "ref")), 0.7, 750.0)
    assert dataclasses.replace(s, counters={}) == dataclasses.replace(ref, counters={})
    old = recording.read_recording(_write(tmp_path / "old", first_window=False))
    np.testing.assert_array_equal(old.update_time, [2.0])


def test_recording_summary_and_results(tmp_path: Path) -> None:
    run = recording.read_recording(_write(tmp_path / "rec"))
    np.testing.assert_allclose(run.time, [0.0, 1.0, 2.0, 3.0], atol=1e-6)
    np.testing.assert_array_equal(run.beta, BETA)
    np.testing.assert_allclose(run.update_time, [0.0, 2.0], atol=1e-9)
    np.testing.assert_array_equal(run.beta_at_updates(), [2.5, 2.75])
    s = recording.summary(run, initial_soc=0.7, fuel_density=750.0)
    assert s.complete and s.samples == 4
    np.testing.assert_array_equal(run.voltage, [240.0, 241.0, 242.0, 243.0])
    np.testing.assert_array_equal(run.current, [0.0, -2.0, -4.0, -6.0])
    assert s.distance_km == pytest.approx(0.010)  # (0 + 2 + 4 + 4) m/s · 1 s
    assert s.terminal_soc == 0.685 and s.fuel_kg == 0.004
    # 0.004 kg / 0.75 kg/L over 0.01 km
    assert s.fuel_l_per_100km == pytest.approx(0.004 / 0.75 / 0.01 * 100.0)
    text = recording.format_summary(s, "t")
    assert "terminal SoC:  68.500 % (initial 70.00 %, -1.500 pp)" in text
    assert "  1: t =      2 s  beta = 2.75000" in text

    out = tmp_path / "results"
    written = recording.write_results(run, s, out)
    assert {p.name for p in written} == {
        "results.csv",
        "results.md",
        "timeseries.csv",
        "graph_run.png",
        "torque_split.png",
    }
    md = (out / "results.md").read_text(encoding="utf-8").split("\n")
    assert md[:3] == ["| quantity | value |", "|---|---|", "| samples | 4 |"]
    assert "| terminal_soc_pct | 68.5000 |" in md and "| complete | True |" in md
    i = md.index("")  # the update table follows after a blank line
    assert md[i + 1 :] == [
        "| update | time (s) | β |",
        "|---|---|---|",
        "| 0 | 0 | 2.50000 |",
        "| 1 | 2 | 2.75000 |",
        "",
    ]
    with (out / "results.csv").open(encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["quantity", "value"] and rows[-1] == ["beta_1", "2.750000"]
    with (out / "timeseries.csv").open(encoding="utf-8") as fh:
        ts = list(csv.DictReader(fh))
    assert list(ts[0]) == [
        "time_s",
        "speed_mps",
        "slope_rad",
        "soc",
        "fuel_cumulative_kg",
        "engine_torque_nm",
        "motor_torque_nm",
        "gear",
    ]
    assert [r["soc"] for r in ts] == [f"{x:.10f}" for x in SOC]
    assert [r["motor_torque_nm"] for r in ts] == ["0.0000", "-1.0000", "-2.0000", "-3.0000"]
    assert [r["gear"] for r in ts] == ["1", "2", "3", "4"]


def test_series_places_each_message_at_its_sample(tmp_path: Path) -> None:
    """A missing torque split (and its β) leaves its sample empty (nan) instead of shifting the
    others; β of each sample is the /hev/beta published with its split."""
    run = recording.read_recording(_write(tmp_path / "rec", skip_split=1))
    s = recording.summary(run, initial_soc=0.7, fuel_density=750.0)
    assert not s.complete
    series = run.series(0.7)
    np.testing.assert_array_equal(series.motor_torque, [0.0, np.nan, -2.0, -3.0])
    np.testing.assert_array_equal(series.gear, [1.0, np.nan, 3.0, 4.0])
    np.testing.assert_array_equal(series.soc, SOC)
    np.testing.assert_array_equal(series.beta, [2.5, np.nan, 2.75, 2.8])
    np.testing.assert_array_equal(series.update_beta, [2.5, 2.75])
    assert series.soc_initial == 0.7 and series.label == "rec"


@pytest.mark.parametrize(
    "kwargs",
    [
        {"columns": codec.DEMAND_COLUMNS_V1},  # a recording made before the quality column
        {"columns": codec.DEMAND_COLUMNS_V2},  # a recording made before the distance column
        {"namespace": "/car1"},  # hev-ecms launch --namespace car1
        {"resent": 2},  # a re-sent sample answered twice
        {"history_origin": False},  # history windows before their time origin (two dims)
    ],
)
def test_recording_variants_read_the_same(tmp_path: Path, kwargs: dict[str, object]) -> None:
    ref = recording.summary(recording.read_recording(_write(tmp_path / "ref")), 0.7, 750.0)
    run = recording.read_recording(_write(tmp_path / "rec", **kwargs))  # type: ignore[arg-type]
    s = recording.summary(run, 0.7, 750.0)
    assert s == ref
    assert run.namespace == kwargs.get("namespace", "")
    np.testing.assert_allclose(run.time, [0.0, 1.0, 2.0, 3.0], atol=1e-6)


def test_recording_of_two_namespaces_needs_one_named(tmp_path: Path) -> None:
    path = _write(tmp_path / "rec", namespace="/car1")
    with BagWriter(tmp_path / "two") as w:
        for ns in ("/car1", "/car2"):
            w.add_topic(ns + topics.DEMAND.name, topics.DEMAND.type, qos_for_topic(topics.DEMAND))
    with pytest.raises(ValueError, match="several namespaces: /car1, /car2"):
        recording.read_recording(tmp_path / "two")
    assert recording.read_recording(path, namespace="/car1").namespace == "/car1"


def test_beta_at_an_update_after_a_dropout_is_the_updates_own_sample(tmp_path: Path) -> None:
    """With a sample missing before an update (a dropout: no demand at drive time 1 s), the
    β of the update at 2 s is the one published with the sample at 2 s, not the third
    sample's (a lookup by index k = t / dt)."""

    run = recording.read_recording(_write(tmp_path / "rec"))
    times = np.array([0.0, 2.0, 3.0, 4.0])  # the same four messages, one second missing
    gappy = dataclasses.replace(run, time=times, split_time=times)
    np.testing.assert_array_equal(gappy.beta_at_updates(), [BETA[0], BETA[1]])
    # an update inside a dropout takes the first sample after it
    late = dataclasses.replace(gappy, update_time=np.array([0.0, 1.0]))
    np.testing.assert_array_equal(late.beta_at_updates(), [BETA[0], BETA[1]])


def test_distance_after_a_dropout_at_the_start_counts_the_samples_period(tmp_path: Path) -> None:
    """A real drive's bag whose receiver lost its fix 508 s after the first sample
    (GPXKit's Sa Calobra ride imported): the summary's distance is still Σ speed · 1 s, not the
    first step's 509 s per sample (launch printed 5883 km for an 11.6 km drive)."""

    run = recording.read_recording(_write(tmp_path / "rec"))
    times = np.array([0.0, 509.0, 510.0, 511.0])  # the same four samples, 508 s missing
    gappy = dataclasses.replace(run, time=times, split_time=times, fuel_time=times)
    assert gappy.dt == 1.0
    s = recording.summary(gappy, initial_soc=0.7, fuel_density=750.0)
    assert s.distance_km == pytest.approx(0.010)  # (0 + 2 + 4 + 4) m/s · 1 s
    assert s.fuel_l_per_100km == pytest.approx(0.004 / 0.75 / 0.01 * 100.0)


def test_the_route_coverage_of_a_launch_is_the_road_the_demand_travelled(tmp_path: Path) -> None:
    """launch's ``route preview:`` line reads the drive's distance where the ecms node looks
    the preview up, the last demand's distance_m (50 m here: a dropout's road included), not
    the simulated samples' speeds integrated (10 m); a recording whose demand has no distance
    (an earlier layout) falls back to those."""
    from hev_ecms_ros.commands.launch import _route_coverage

    diagnostics = {
        "replay_node": {"route_preview": "r.gpx: 60 m"},
        "ecms_node": {"route_preview_m": "60.0"},
    }
    run = recording.read_recording(_write(tmp_path / "rec"))
    np.testing.assert_array_equal(run.travelled, TRAVELLED)
    run = dataclasses.replace(run, diagnostics=diagnostics)
    assert _route_coverage(run) == "r.gpx, 0.06 km (drive 0.05 km)"
    old = recording.read_recording(_write(tmp_path / "old", columns=codec.DEMAND_COLUMNS_V1))
    assert np.all(np.isnan(old.travelled))
    old = dataclasses.replace(old, diagnostics=diagnostics)
    assert _route_coverage(old) == "r.gpx, 0.06 km (drive 0.01 km)"


def test_the_summary_says_how_many_samples_fell_short_of_the_demand(tmp_path: Path) -> None:
    """The plant node's count of samples whose split could not deliver the demand (its last
    /diagnostics status) is a summary line, as the offline run's ``shortfall_count``; no line
    without a shortfall."""
    run = recording.read_recording(_write(tmp_path / "rec", plant_shortfalls=2))
    s = recording.summary(run, initial_soc=0.7, fuel_density=750.0)
    assert s.shortfalls == 2
    text = recording.format_summary(s, "t")
    want = "shortfall:     2 of 4 samples: demand the powertrain could not deliver (plant_node)"
    assert want in text.splitlines()
    ref = recording.summary(recording.read_recording(_write(tmp_path / "ref")), 0.7, 750.0)
    assert ref.shortfalls == 0 and "shortfall" not in recording.format_summary(ref, "t")
