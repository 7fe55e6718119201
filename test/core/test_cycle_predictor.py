"""CyclePredictor: output shape and physics, validity against independent statistics, errors."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from hev_ecms_ros.core.cycle_predictor import (
    CyclePredictor,
    PredictorParams,
    load_predictor_params,
    parse_predictor_params,
)
from hev_ecms_ros.core.cycles import DriveCycle
from hev_ecms_ros.core.powertrain.vehicle import BodyParams
from hev_ecms_ros.core.scenario import database_cycle

BODY = BodyParams(1590.0, 0.013, 0.32, 2.2, 1.2, 9.81, 0.3)  # paper Table 1


@pytest.fixture(scope="module")
def history() -> DriveCycle:
    return database_cycle()


@pytest.fixture(scope="module")
def predictor() -> CyclePredictor:
    return CyclePredictor(load_predictor_params(), BODY)


def _mtf_loop(speed: np.ndarray, slope: np.ndarray, dt: float) -> float:
    """Eq. 8 by a scalar loop, acceleration as the backward difference of speed."""
    work = dist = 0.0
    for k in range(speed.size):
        a = 0.0 if k == 0 else (speed[k] - speed[k - 1]) / dt
        v, th = float(speed[k]), float(slope[k])
        f = 1590 * a + 1590 * 9.81 * math.sin(th) + 0.5 * 1.2 * 0.32 * 2.2 * v * v
        if v > 0:
            f += 0.013 * 1590 * 9.81 * math.cos(th)
        if f > 0:
            work += f * v * dt
            dist += v * dt
    return work / dist


def test_prediction_is_a_valid_continuation(history: DriveCycle, predictor: CyclePredictor) -> None:
    pred = predictor.predict(history, 900.0, seed=1)
    c = pred.cycle
    assert c.n_samples == 900
    assert c.time[0] == pytest.approx(history.time[-1] + 1.0)
    assert c.dt == pytest.approx(1.0)
    assert np.all(c.speed >= 0)
    assert np.all(np.abs(c.slope) <= math.radians(10.5))  # the road is within ±10°
    # altitude continues from the history's last altitude over the predicted road
    dh = c.speed * np.sin(c.slope)
    np.testing.assert_allclose(c.altitude, history.altitude[-1] + np.cumsum(dh), atol=1e-9)
    assert pred.valid
    assert 1 <= pred.tries <= predictor.params.max_tries
    # validity recomputed independently (loops / numpy statistics on the returned cycle)
    ref_mtf = _mtf_loop(history.speed, history.slope, 1.0)
    got = {
        "mtf": _mtf_loop(c.speed, c.slope, 1.0) / ref_mtf - 1,
        "mean_speed": c.speed.mean() / history.speed.mean() - 1,
        "max_speed": c.speed.max() / history.speed.max() - 1,
        "std_speed": c.speed.std() / history.speed.std() - 1,
    }
    for name, value in got.items():
        assert abs(value) <= 0.15 + 1e-12, name
        assert pred.report.relative[name] == pytest.approx(value, abs=1e-9)
    assert pred.report.failed == ()
    assert set(pred.timings) >= {"build", "generate", "smooth", "validate", "total"}


def test_prediction_is_smooth(history: DriveCycle, predictor: CyclePredictor) -> None:
    """Eq. 9 removes the precise-mode class jumps: accelerations stay in a plausible range."""
    pred = predictor.predict(history, 900.0, seed=2)
    assert np.abs(pred.cycle.accel).max() < 4.0  # m/s², far below the raw jumps of 8 km/h/s


def test_same_seed_same_prediction(history: DriveCycle, predictor: CyclePredictor) -> None:
    a = predictor.predict(history, 450.0, seed=5)
    b = predictor.predict(history, 450.0, seed=5)
    c = predictor.predict(history, 450.0, seed=6)
    np.testing.assert_array_equal(a.cycle.speed, b.cycle.speed)
    assert a.tries == b.tries
    assert not np.array_equal(a.cycle.speed, c.cycle.speed)


def test_compiled_and_numpy_walks_predict_the_same_cycle(history: DriveCycle) -> None:
    """The predictor node uses numpy's walk (``compiled_walk=False``), the offline runs the
    compiled one: the same seed gives the same prediction on both."""
    a = CyclePredictor(compiled_walk=True).predict(history, 300.0, seed=11)
    b = CyclePredictor(compiled_walk=False).predict(history, 300.0, seed=11)
    assert np.array_equal(a.cycle.speed, b.cycle.speed)
    assert np.array_equal(a.cycle.slope, b.cycle.slope)
    assert (a.valid, a.tries, a.fallbacks) == (b.valid, b.tries, b.fallbacks)


def test_first_valid_try_wins_regardless_of_max_tries(history: DriveCycle) -> None:
    p = load_predictor_params()
    short = CyclePredictor(dataclasses.replace(p, max_tries=p.batch_size * 3), BODY)
    long = CyclePredictor(dataclasses.replace(p, max_tries=1000), BODY)
    a, b = short.predict(history, 900.0, seed=3), long.predict(history, 900.0, seed=3)
    assert a.valid
    np.testing.assert_array_equal(a.cycle.speed, b.cycle.speed)
    assert a.tries == b.tries


def test_impossible_tolerance_returns_best_and_says_so(history: DriveCycle) -> None:
    p = dataclasses.replace(load_predictor_params(), tolerance=0.0, max_tries=70)
    pred = CyclePredictor(p, BODY).predict(history, 300.0, seed=0)
    assert not pred.valid
    assert pred.tries == 70
    assert pred.report.failed  # names the failing criteria
    assert pred.report.worst in pred.report.failed
    assert pred.cycle.n_samples == 300


def test_integrated_mode_predicts_too(history: DriveCycle) -> None:
    p = dataclasses.replace(load_predictor_params(), velocity_mode="integrated")
    pred = CyclePredictor(p, BODY).predict(history, 900.0, seed=4)
    assert pred.cycle.n_samples == 900
    assert np.all(pred.cycle.speed >= 0)
    assert pred.valid


def test_standstill_history_predicts_standstill(predictor: CyclePredictor) -> None:
    hist = DriveCycle("stop", np.arange(200.0), np.zeros(200), np.full(200, 0.02))
    pred = predictor.predict(hist, 100.0, seed=0)
    assert pred.valid
    np.testing.assert_array_equal(pred.cycle.speed, 0.0)


def test_malformed_inputs_raise(history: DriveCycle, predictor: CyclePredictor) -> None:
    with pytest.raises(ValueError, match="too short"):
        predictor.predict(history.window(0, 60), 30.0, seed=0)
    with pytest.raises(ValueError, match="multiple"):
        predictor.predict(history, 900.5, seed=0)
    with pytest.raises(ValueError, match="positive"):
        predictor.predict(history, -5.0, seed=0)
    with pytest.raises(ValueError, match="positive"):
        predictor.predict(history, float("nan"), seed=0)
    with pytest.raises(ValueError, match="seed"):
        predictor.predict(history, 900.0, seed=-1)
    with pytest.raises(ValueError, match="DriveCycle"):
        predictor.predict(history.speed, 900.0, seed=0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="NaN"):  # a NaN history cannot even be built
        speed = history.speed.copy()
        speed[10] = np.nan
        predictor.predict(DriveCycle("bad", history.time, speed, history.slope), 900.0, seed=0)


def test_default_config_loads_with_the_papers_values() -> None:
    p = load_predictor_params()
    assert p.v_res == pytest.approx(8 / 3.6)
    assert p.a_res == pytest.approx(0.2)
    assert p.slope_res == pytest.approx(math.radians(0.5))
    assert p.span == 8
    assert p.tolerance == pytest.approx(0.15)
    assert p.max_tries == 200


def _config() -> dict:
    from hev_ecms_ros.core.config import config_dir

    return yaml.safe_load((config_dir() / "predictor.yaml").read_text())


@pytest.mark.parametrize(
    ("section", "key", "value", "match"),
    [
        ("grid", "v_res_kmh", 0.0, "grid.v_res_kmh"),
        ("grid", "slope_res_deg", -1, "grid.slope_res_deg"),
        ("validity", "tolerance", "x", "validity.tolerance"),
        ("validity", "max_tries", 0, "validity.max_tries"),
        ("generation", "velocity_mode", "exact", "generation.velocity_mode"),
        ("smoothing", "span_samples", 1.5, "smoothing.span_samples"),
        ("grid", "extra", 1, "unknown key"),
    ],
)
def test_loader_rejects_bad_values(section: str, key: str, value: object, match: str) -> None:
    data = _config()
    data[section][key] = value
    with pytest.raises(ValueError, match=match):
        parse_predictor_params(data)


def test_loader_rejects_missing_keys(tmp_path: Path) -> None:
    data = _config()
    del data["history"]["min_samples"]
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ValueError, match="min_samples"):
        load_predictor_params(path)
    with pytest.raises(ValueError, match="velocity_mode"):
        PredictorParams(velocity_mode="fast")
