"""Reading a graph recording (hev_ecms_ros.recording) and its results (core.report).

The recording is made here with the bag writer from hand-chosen values (what the graph would have
published for 4 samples, H = 2 s), so every figure of the summary and of the tables is known.
"""

from __future__ import annotations

import csv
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


def _write(path: Path, skip_split: int | None = None) -> Path:
    from std_msgs.msg import Float64

    with BagWriter(path) as w:
        for t in recording.READ_TOPICS:
            w.add_topic(t.name, t.type, qos_for_topic(t))
        log = T0_NS
        for k, v in enumerate(SPEED):
            ns = T0_NS + k * 10**9
            if k % 2 == 0:  # the window before update k/2: [k - 2, k) in drive time
                window = np.column_stack([np.arange(k - 2.0, k), [1.0, 1.0], [0.0, 0.0], [0, 0]])
                w.write(topics.HISTORY.name, serialize(codec.pack_series(window)), log)
            demand = codec.pack_sample([ns * 1e-9, v, 0.0, 0.0], codec.DEMAND_COLUMNS)
            w.write(topics.DEMAND.name, serialize(demand), log + 2)
            if k != skip_split:
                w.write(topics.BETA.name, serialize(Float64(data=BETA[k])), log + 2)
                split = codec.TorqueSplit(ns, 1.0 + k, 100.0, 100.0, 10.0 * k, MOTOR[k])
                w.write(topics.GEAR.name, serialize(codec.pack_gear(split)), log + 3)
                w.write(
                    topics.TORQUE_SPLIT.name, serialize(codec.pack_torque_split(split)), log + 3
                )
            battery = codec.pack_battery(ns, SOC[k], 240.0 + k, -2.0 * k, 6.0)
            w.write(topics.BATTERY.name, serialize(battery), log + 4)
            state = codec.pack_sample([ns * 1e-9, 0.001, FUEL[k], SOC[k]], codec.FUEL_COLUMNS)
            w.write(topics.FUEL.name, serialize(state), log + 5)
            log += 10
    return path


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
