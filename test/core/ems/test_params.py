"""The config/ecms.yaml loader."""

from __future__ import annotations

import pytest

from hev_ecms_ros.core.config import load_yaml
from hev_ecms_ros.core.ems import (
    parse_ecms_params,
)


def test_config_loader_rejects_unknown_and_out_of_range():
    data = load_yaml("ecms")
    parse_ecms_params(data)
    bad = {**data, "ecms": {**data["ecms"], "bogus": 1}}
    with pytest.raises(ValueError, match="bogus"):
        parse_ecms_params(bad)
    bad = {**data, "ecms": {**data["ecms"], "n_candidates": 1}}
    with pytest.raises(ValueError, match="n_candidates"):
        parse_ecms_params(bad)
    bad = {**data, "predictive": {**data["predictive"], "invalid_prediction": "maybe"}}
    with pytest.raises(ValueError, match="invalid_prediction"):
        parse_ecms_params(bad)
    bad = {**data, "dp": {**data["dp"], "soc_min": 0.9}}
    with pytest.raises(ValueError, match="soc_min"):
        parse_ecms_params(bad)


def test_the_terrain_reserve_is_read_in_seconds_and_checked():
    data = load_yaml("ecms")
    fb = data["feedback"]
    assert parse_ecms_params(data).feedback.terrain_reserve == fb["terrain_reserve_s"]
    with pytest.raises(ValueError, match="terrain_reserve_s"):
        parse_ecms_params({**data, "feedback": {**fb, "terrain_reserve_s": -1.0}})
    missing = {k: v for k, v in fb.items() if k != "terrain_reserve_s"}
    with pytest.raises(ValueError, match=r"missing key.*terrain_reserve_s"):
        parse_ecms_params({**data, "feedback": missing})


def test_the_ceiling_spare_is_one_of_its_named_rules():
    data = load_yaml("ecms")
    la = data["lookahead"]
    for rule in ("none", "thrown_away", "no_rise"):
        parsed = parse_ecms_params({**data, "lookahead": {**la, "ceiling_spare": rule}})
        assert parsed.lookahead.ceiling_spare == rule
    # YAML reads a bare off / false as a boolean: refused with the rule's names
    for bad in (False, "off", "thrown-away"):
        with pytest.raises(ValueError, match=r"lookahead\.ceiling_spare: must be one of none"):
            parse_ecms_params({**data, "lookahead": {**la, "ceiling_spare": bad}})


def test_the_replan_period_is_seconds_and_zero_turns_it_off():
    from hev_ecms_ros.core.onboard import OnboardEms
    from hev_ecms_ros.core.powertrain import Powertrain

    data = load_yaml("ecms")
    la = data["lookahead"]
    pt = Powertrain()
    for period, dt, steps in ((0, 1.0, 0), (30, 1.0, 30), (30.0, 0.5, 60), (0.2, 1.0, 1)):
        p = parse_ecms_params({**data, "lookahead": {**la, "replan_s": period}})
        assert p.lookahead.replan_s == period
        assert OnboardEms(pt, p, 0.7, dt, "lookahead").replan_steps == steps
        # only a law that plans re-plans
        assert OnboardEms(pt, p, 0.7, dt, "aecms-terrain").replan_steps == 0
    for bad in (-1.0, True, "60 s"):
        with pytest.raises(ValueError, match=r"lookahead\.replan_s: "):
            parse_ecms_params({**data, "lookahead": {**la, "replan_s": bad}})


def test_where_dp_prices_a_shortfall_is_one_of_its_named_rules():
    data = load_yaml("ecms")
    dp = data["dp"]
    for rule in ("avoidable", "every"):
        parsed = parse_ecms_params({**data, "dp": {**dp, "price_shortfall": rule}})
        assert parsed.dp.price_shortfall == rule
    for bad in (True, "always", "Avoidable"):
        with pytest.raises(ValueError, match=r"dp\.price_shortfall: must be one of avoidable"):
            parse_ecms_params({**data, "dp": {**dp, "price_shortfall": bad}})
    missing = {k: v for k, v in dp.items() if k != "price_shortfall"}
    with pytest.raises(ValueError, match=r"missing key.*price_shortfall"):
        parse_ecms_params({**data, "dp": missing})
