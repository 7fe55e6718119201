"""The scenarios and the database of config/scenario.yaml, and its loader."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from hev_ecms_ros.core import cycles as cy
from hev_ecms_ros.core.config import config_dir
from hev_ecms_ros.core.scenario import (
    database_cycle,
    load_scenario_config,
    scenario,
    scenario_cycle,
)


# --- composition and scenarios --------------------------------------------------------------
def test_concatenate_and_scenarios():
    two = cy.repeat(cy.wltc3b(), 2)
    assert two.n_samples == 3601 and two.duration == 3600.0
    assert two.distance == pytest.approx(2 * cy.wltc3b().distance, rel=1e-12)
    s1 = scenario_cycle(1)
    s2 = scenario_cycle(2)
    assert (s1.n_samples, s1.duration) == (3601, 3600.0)
    assert (s2.n_samples, s2.duration) == (3641, 3640.0)
    np.testing.assert_array_equal(s1.speed, two.speed)
    joined = np.concatenate([cy.wltc3b().speed, cy.nedc().speed[1:], cy.jn1015().speed[1:]])
    np.testing.assert_array_equal(s2.speed, joined)
    with pytest.raises(ValueError, match="unknown scenario 3"):
        scenario_cycle(3)
    with pytest.raises(ValueError, match="road: must be one of flat, closed"):
        scenario_cycle(1, road="hilly")


def test_scenarios_are_flat_by_default():
    """The paper's test scenarios: the standard cycles without slope (section 5.1)."""
    for n in (1, 2):
        for c in (scenario_cycle(n), scenario_cycle(n, road="flat"), scenario(n)):
            assert np.all(c.slope == 0.0) and np.all(c.altitude == 0.0)


def test_closed_scenarios():
    cfg = load_scenario_config()
    for n in (1, 2):
        c = scenario_cycle(n, road="closed")
        np.testing.assert_array_equal(c.speed, scenario_cycle(n).speed)
        assert c.altitude[-1] == c.altitude[0]
        assert np.max(np.abs(np.tan(c.slope))) <= cfg.closed_road.max_grade + 1e-12
        assert np.ptp(c.slope) > math.radians(3.0)  # a hilly road, not flat
        assert c.name == f"scenario{n}@closed{cfg.scenarios[n].seed}"
    assert not np.array_equal(
        scenario_cycle(1, road="closed", seed=99).slope, scenario_cycle(1, road="closed").slope
    )


def _write_config(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "scenario.yaml"
    p.write_text(text, encoding="utf-8")
    return p


GOOD = """
road: {segment_length_min: 100, segment_length_max: 500, slope_min_deg: -10,
       slope_max_deg: 10, blend_length: 50}
closed_road: {max_grade_pct: 6, wavelength_min_m: 2000, wavelength_max_m: 10000, seed: 4}
database: {cycle: wltc3b, seed: 3}
scenarios:
  1: {cycles: [wltc3b, wltc3b], seed: 1}
initial_soc: 0.7
"""


def test_scenario_config_loader(tmp_path):
    cfg = load_scenario_config(_write_config(tmp_path, GOOD))
    assert cfg.road.slope_max == pytest.approx(math.radians(10))
    assert cfg.scenarios[1].cycles == ("wltc3b", "wltc3b") and cfg.database_seed == 3
    assert cfg.closed_road == cy.ClosedRoadParams(0.06, 2000.0, 10000.0, 4)
    shipped = load_scenario_config()
    assert shipped.initial_soc == 0.70
    assert shipped.scenarios[1].cycles == ("wltc3b", "wltc3b")
    assert shipped.scenarios[2].cycles == ("wltc3b", "nedc", "jn1015")
    assert shipped.road.slope_min == pytest.approx(math.radians(-10))
    assert shipped.closed_road.max_grade == pytest.approx(0.06)
    bad = [
        (GOOD.replace("initial_soc: 0.7", "initial_soc: 1.7"), "initial_soc: must be <= 1"),
        (GOOD + "extra: 1\n", "unknown key.*extra"),
        (GOOD.replace("blend_length: 50", "blend_length: 150"), "blend_length"),
        (GOOD.replace("slope_max_deg: 10", "slope_max_deg: 60"), "slope_max_deg"),
        (GOOD.replace("cycle: wltc3b", "cycle: udds"), "database.cycle: unknown cycle"),
        (GOOD.replace("seed: 3", "seed: -3"), "database.seed"),
        (GOOD.replace(", seed: 1}", ", sede: 1}"), r"scenarios\.1: unknown key.*sede"),
        (GOOD.replace("max_grade_pct: 6", "max_grade_pct: 0"), "max_grade_pct: must be > 0"),
        (GOOD.replace("seed: 4}", "seed: 4, extra: 1}"), r"closed_road: unknown key.*extra"),
    ]
    for text, match in bad:
        with pytest.raises(ValueError, match=match):
            load_scenario_config(_write_config(tmp_path, text))


def test_the_closed_road_is_no_steeper_than_the_steepest_road(tmp_path, monkeypatch):
    """The closed road's design grade is bounded by config/gnss.yaml ``max_grade_pct`` (the
    steepest road, the clip of every observed slope), not by a bound of its own: 35 % loads
    under the shipped 37.45 %, 40 % is refused naming that file, and with a steepest road of
    20 % a 25 % closed road is refused (its peaks would be clipped when observed)."""
    steep = load_scenario_config(_write_config(tmp_path, GOOD.replace("pct: 6,", "pct: 35,")))
    assert steep.closed_road.max_grade == pytest.approx(0.35)
    with pytest.raises(
        ValueError,
        match=r"^scenario\.closed_road\.max_grade_pct: 40 % is steeper than the steepest road "
        r"\(37\.45 %, config/gnss\.yaml max_grade_pct\)$",
    ):
        load_scenario_config(_write_config(tmp_path, GOOD.replace("pct: 6,", "pct: 40,")))
    cfg = tmp_path / "config"
    shutil.copytree(config_dir(), cfg)
    gnss = cfg / "gnss.yaml"
    text = gnss.read_text(encoding="utf-8")
    assert "\nmax_grade_pct: 37.45\n" in text
    gnss.write_text(text.replace("\nmax_grade_pct: 37.45\n", "\nmax_grade_pct: 20\n"), "utf-8")
    monkeypatch.setenv("HEV_ECMS_CONFIG_DIR", str(cfg))
    with pytest.raises(ValueError, match=r"25 % is steeper than the steepest road \(20 %"):
        load_scenario_config(_write_config(tmp_path, GOOD.replace("pct: 6,", "pct: 25,")))


def test_prior_history_is_the_tail_of_the_database():
    from hev_ecms_ros.core.scenario import prior_history

    prior = prior_history(450.0)  # history_factor 2: the last 900 s
    assert prior is not None and prior.n_samples == 900
    db = database_cycle()
    np.testing.assert_array_equal(prior.speed, db.speed[-900:])
