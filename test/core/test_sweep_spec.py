"""Sweep specs, cell keys and the record store, without a cluster.

References: hand calculations (eq. 12 mass build-up of a capacity override, the product's cell
count), the vehicle loader's own messages, ``report.corrected_fuel_kg`` for the run scalars a
sweep cell sends back.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest
import yaml

from hev_ecms_ros.cli import main
from hev_ecms_ros.commands.sweep import load_case
from hev_ecms_ros.core import sweep
from hev_ecms_ros.core.config import config_dir
from hev_ecms_ros.core.powertrain.params import parse_vehicle_params
from hev_ecms_ros.core.strategies import strategy_names
from hev_ecms_ros.core.sweep.spec import vehicle_data

TRIP = "time_s,speed_kmh\n0,0\n20,40\n60,40\n80,0\n100,0\n"


def _spec(tmp_path: Path, **data: Any) -> sweep.SweepSpec:
    (tmp_path / "trip.csv").write_text(TRIP, encoding="utf-8")
    return sweep.parse_spec(data, tmp_path)


BAD = [
    ({"cycles": [1], "colour": "red"}, "unknown key(s) colour"),
    ({"roads": ["flat"]}, "cycles: missing"),
    ({"cycles": []}, "cycles: empty"),
    ({"cycles": [1], "strategies": []}, "strategies: empty"),
    ({"cycles": [1], "horizons": []}, "horizons: empty"),
    ({"cycles": [1], "vehicle": []}, "vehicle: empty"),
    ({"cycles": [1], "strategies": ["predictive", "magic"]}, "strategies[1]: strategy: must be"),
    ({"cycles": ["wltc4"]}, "cycles[0]: cycle file not found"),
    ({"cycles": [{"standard": "wltc4"}]}, "cycles[0]: unknown standard cycle 'wltc4'"),
    ({"cycles": [7]}, "cycles[0]: unknown scenario 7"),
    ({"cycles": [{"scenario": 1, "road": "x"}]}, "cycles[0]: expected one of"),
    ({"cycles": [True]}, "cycles[0]: expected a scenario number"),
    ({"cycles": [1, 1]}, "cycles: 1 appears twice"),
    ({"cycles": ["trip.csv", "./trip.csv"]}, "cycles: a file appears twice"),
    ({"cycles": [1], "roads": ["hilly"]}, "roads[0]: road: must be one of flat, closed"),
    ({"cycles": [1], "horizons": [450.5]}, "horizons[0]: must be a whole number"),
    ({"cycles": [1], "horizons": [1]}, "horizons[0]: must be a whole number of seconds >= 2"),
    ({"cycles": [1], "horizons": [450, 30]}, "horizons[1]: H = 30 s gives a 60 s history"),
    ({"cycles": [1], "seeds": 0}, "seeds: a count K must be >= 1"),
    ({"cycles": [1], "seeds": [0, -1]}, "seeds[1]: a seed index must be an integer >= 0"),
    ({"cycles": [1], "seeds": [2, 2]}, "seeds: 2 appears twice"),
    ({"cycles": [1], "seeds": 1.5}, "seeds: expected a count K"),
    ({"cycles": [1], "route": "nowhere.gpx"}, "route: route file not found: "),
    ({"cycles": [1], "route": ["trip.csv"]}, "route: expected the path of a route file"),
    (
        {"cycles": [1], "vehicle": [{}, {"body.mass": 1700}]},
        "vehicle[1]: unknown key 'body.mass': body has no 'mass'",
    ),
    (
        {"cycles": [1], "vehicle": [{"battery.capacity": 8}]},
        "vehicle[0]: unknown key 'battery.capacity': battery has no 'capacity' (its keys: ",
    ),
    ({"cycles": [1], "vehicle": [{"motor": 1}]}, "vehicle[0]: 'motor' is a section"),
    ({"cycles": [1], "vehicle": [{"battery..x": 1}]}, "vehicle[0]: bad key 'battery..x'"),
    ({"cycles": [1], "vehicle": [[1]]}, "vehicle[0]: expected a mapping"),
    (
        {"cycles": [1], "vehicle": [{"battery.capacity_ah": -1}]},
        "vehicle[0] (battery.capacity_ah=-1): rejected by the vehicle loader: battery.capacity_ah",
    ),
    (
        {"cycles": [1], "vehicle": [{"battery.cells_in_series": 66.0}]},
        "expected an integer, got 66.0",
    ),
]


@pytest.mark.parametrize(("data", "message"), BAD)
def test_bad_specs_are_refused_with_the_key(tmp_path: Path, data: Any, message: str) -> None:
    with pytest.raises(ValueError) as err:
        _spec(tmp_path, **data)
    assert message in str(err.value)


def test_body_mass_points_at_the_mass_build_up(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"mass\.equivalent_inertia_mass"):
        _spec(tmp_path, cycles=[1], vehicle=[{"body.mass": 1700}])


def test_a_bad_spec_file_stops_before_anything_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = tmp_path / "s.yaml"
    spec.write_text("cycles: [1]\nstrategies: [predictive, nope]\n", encoding="utf-8")
    out = tmp_path / "out"
    assert main(["sweep", "--spec", str(spec), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "s.yaml: strategies[1]: strategy: must be one of" in err and "'nope'" in err
    assert not out.exists()
    spec.write_text("cycles: [1\n", encoding="utf-8")
    assert main(["sweep", "--spec", str(spec), "--out", str(out)]) == 2
    assert "not valid YAML" in capsys.readouterr().err
    assert main(["sweep", "--spec", str(tmp_path / "none.yaml"), "--out", str(out)]) == 2
    assert "sweep spec not found" in capsys.readouterr().err
    spec.write_text("cycles: [1]\n", encoding="utf-8")
    args = ["sweep", "--spec", str(spec), "--out", str(out), "--scheduler", "tcp://x:1"]
    assert main([*args, "--workers", "2"]) == 2
    assert "does not apply to --scheduler" in capsys.readouterr().err
    assert not out.exists()


def test_defaults_forms_and_the_product(tmp_path: Path) -> None:
    s = _spec(
        tmp_path,
        cycles=[1, "scenario2", "NEDC", {"standard": "jn1015"}, {"file": "trip.csv"}],
        roads=["flat", "closed"],
        strategies=["predictive", "aecms", "dp"],
        horizons=[450, 900],
        seeds=3,
        vehicle=[{}, {"battery.capacity_ah": 8}],
    )
    assert [(c.kind, c.value) for c in s.cycles[:4]] == [
        ("scenario", "1"),
        ("scenario", "2"),
        ("standard", "nedc"),
        ("standard", "jn1015"),
    ]
    assert s.cycles[4].kind == "file" and Path(s.cycles[4].value) == tmp_path / "trip.csv"
    assert s.seeds == (0, 1, 2) and s.horizons == (450.0, 900.0)
    assert [v.label for v in s.vehicles] == ["base", "battery.capacity_ah=8"]
    d = sweep.parse_spec({"cycles": [1]}, tmp_path)
    assert d.strategies == strategy_names() and d.roads == ("flat",)
    assert d.horizons == (900.0,) and d.seeds == (0,) and d.vehicles == (sweep.VehicleVariant(),)
    # cases: 4 cycles x 2 roads + the file once (it keeps its own road) = 9; per case x vehicle:
    # 2 references + predictive 2 H x 3 seeds + aecms 3 seeds (it does not use H); dp is a
    # reference and runs once
    plan = sweep.make_plan(s, load_case)
    assert len(plan.cases) == 9
    assert len(plan.cells) == 9 * 2 * (2 + 2 * 3 + 3)
    assert len({c.key for c in plan.cells}) == len(plan.cells)
    assert plan.cases["trip"].road == "file"


def test_a_capacity_override_goes_through_the_loader(tmp_path: Path) -> None:
    """eq. 12: m = m_int + k1·P_ice + k2·P_em + k3·Q: 2 Ah more add k3·2 = 7.5·2 = 15 kg."""
    s = _spec(tmp_path, cycles=[1], vehicle=[{}, {"battery.capacity_ah": 8}])
    base, big = (parse_vehicle_params(vehicle_data(v)) for v in s.vehicles)
    assert base.battery.capacity_ah == 6.0 and big.battery.capacity_ah == 8.0
    assert big.body.mass - base.body.mass == pytest.approx(15.0, abs=1e-9)
    assert big.engine == base.engine


def test_keys_follow_the_inputs_and_the_config(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    s = _spec(tmp_path, cycles=["trip.csv", "nedc"], strategies=["aecms"])
    keys = [c.key for c in sweep.make_plan(s, load_case).cells]
    assert keys == [c.key for c in sweep.make_plan(s, load_case).cells]  # stable
    (tmp_path / "trip.csv").write_text(TRIP.replace("20,40", "20,41"), encoding="utf-8")
    moved = [c.key for c in sweep.make_plan(s, load_case).cells]
    assert moved[:3] != keys[:3] and moved[3:] == keys[3:]  # only the file's cells
    cfg = tmp_path / "config"
    shutil.copytree(config_dir(), cfg)
    monkeypatch.setenv("HEV_ECMS_CONFIG_DIR", str(cfg))
    assert [c.key for c in sweep.make_plan(s, load_case).cells] == moved  # same content
    ecms = cfg / "ecms.yaml"
    ecms.write_text(ecms.read_text(encoding="utf-8") + "\n# edited\n", encoding="utf-8")
    assert not set(c.key for c in sweep.make_plan(s, load_case).cells) & set(moved)


def test_a_route_is_read_from_the_spec_directory_and_keys_its_cells(tmp_path: Path) -> None:
    """``route``: a file beside the spec, the lookahead preview of every cycle; its content is
    in every cell's key (another route's runs are other runs), a spec without one keeps its
    keys."""
    (tmp_path / "r.csv").write_text("distance_m,altitude_m\n0,10\n1000,20\n", encoding="utf-8")
    plain = _spec(tmp_path, cycles=["trip.csv", "nedc"], strategies=["aecms"])
    routed = _spec(tmp_path, cycles=["trip.csv", "nedc"], strategies=["aecms"], route="r.csv")
    assert plain.route is None and routed.route == (tmp_path / "r.csv").resolve()
    keys = [c.key for c in sweep.make_plan(plain, load_case).cells]
    with_route = [c.key for c in sweep.make_plan(routed, load_case).cells]
    assert not set(keys) & set(with_route)
    (tmp_path / "r.csv").write_text("distance_m,altitude_m\n0,10\n1000,30\n", encoding="utf-8")
    assert not set(with_route) & {c.key for c in sweep.make_plan(routed, load_case).cells}


def test_the_store_keeps_the_last_record_and_skips_a_torn_line(tmp_path: Path) -> None:
    store = sweep.CellStore(tmp_path)
    store.append({"key": "a", "status": "failed", "error": "E", "traceback": "Traceback\n"})
    store.append({"key": "b", "status": "ok", "x": float("nan")})
    with store.path.open("a", encoding="utf-8") as fh:
        fh.write('{"key": "c", "stat')  # a crash while writing
    store.append({"key": "a", "status": "ok"})
    recs = store.load()
    assert store.skipped_lines == 1
    assert sorted(recs) == ["a", "b"] and recs["a"]["status"] == "ok"
    assert (tmp_path / "errors" / "a.txt").read_text(encoding="utf-8") == "Traceback\n"
    lines = store.path.read_text(encoding="utf-8").splitlines()
    assert json.loads(lines[0])["traceback_file"] == "errors/a.txt"
    with store.lock(), pytest.raises(ValueError, match="another sweep"), store.lock():
        pass


def test_run_figures_follow_the_report_conventions() -> None:
    from hev_ecms_ros.core import evaluate as ev
    from hev_ecms_ros.core.powertrain import Powertrain, load_vehicle_params
    from hev_ecms_ros.core.report import corrected_fuel_kg, corrected_l_per_100km

    pt = Powertrain(load_vehicle_params())
    case = load_case(sweep.CycleItem("standard", "jn1015", "jn1015"), "flat")
    run = ev.reference_run(case, "ecms-opt", pt, ev.load_ecms_params())
    f = ev.RunFigures.of(run)
    for kg in (0.0, 0.39, 2.0):
        assert f.corrected_fuel_kg(kg) == corrected_fuel_kg(run.result, kg)
        assert f.l_per_100km(f.corrected_fuel_kg(kg)) == pytest.approx(
            corrected_l_per_100km(run.result, kg), rel=1e-14
        )
    assert f.l_per_100km(f.fuel_kg) == pytest.approx(run.result.fuel_l_per_100km, rel=1e-14)


def test_dry_run_counts_without_running(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = tmp_path / "s.yaml"
    (tmp_path / "trip.csv").write_text(TRIP, encoding="utf-8")
    spec.write_text(
        yaml.safe_dump({"cycles": ["trip.csv"], "strategies": ["aecms"], "seeds": 4}),
        encoding="utf-8",
    )
    out = tmp_path / "out"
    assert main(["sweep", "--spec", str(spec), "--out", str(out), "--dry-run"]) == 0
    assert "cells: 6 at most" in capsys.readouterr().out  # 2 references + 4 seeds
    assert not out.exists()
