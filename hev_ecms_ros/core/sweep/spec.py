"""A sweep specification (``SWEEP.yaml``): the axes whose product is the set of runs.

```yaml
cycles: [1, 2, wltc3b, trips/commute.csv]   # scenario numbers, standard names, cycle files
roads: [flat, closed]                       # default [flat]; a file keeps its own road
strategies: all                             # registry names, or all (default)
horizons: [450, 900]                        # s, default [900]; strategies that use H only
seeds: 10                                   # K (seed indices 0..K-1) or a list of indices
vehicle: [{}, {battery.capacity_ah: 8}]     # overrides of config/vehicle.yaml, default [{}]
route: routes/commute.gpx                   # optional: the lookahead strategies' route preview
```

A cycle is a scenario number (``1``, or ``scenario1``), a standard cycle name (``wltc3b``,
``nedc``, ``jn1015``) or a file as ``hev-ecms evaluate --cycle`` reads it (a CSV of
``time_s,speed_kmh[,altitude_m]`` or a GNSS bag), relative to the spec's directory; the
explicit forms ``{scenario: 1}``, ``{standard: nedc}``, ``{file: PATH}`` say the same.

``route`` is a route file as ``hev-ecms evaluate --route`` reads it (GPX, TCX or CSV,
``commands.route_input``), relative to the spec's directory: the route preview of every cycle of
the spec, as ``--route`` is of every cycle of an evaluate run (without it, each cycle's own
road); the key checks that the file exists, the command reads it.

A vehicle variant maps dotted keys of config/vehicle.yaml (``battery.capacity_ah``,
``mass.equivalent_inertia_mass``) to values; the variant is parsed by the vehicle loader itself
(``powertrain.params.parse_vehicle_params``), so a value it rejects is rejected here, and a key
that vehicle.yaml does not have is an error naming it. ``{}`` is the configured vehicle.

Everything is checked by :func:`parse_spec` before any run starts: unknown or missing keys,
empty or repeated axis entries, unknown strategies, scenarios and standard cycles, missing
files, bad horizons and seeds, bad overrides. Whether a cycle file parses is not: a file that
does not is recorded as failed runs (``core.sweep.run``), the sweep goes on.
"""

from __future__ import annotations

import copy
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from hev_ecms_ros.core.config import load_yaml

KEYS = ("cycles", "roads", "strategies", "horizons", "seeds", "vehicle", "route")
CYCLE_KINDS = ("scenario", "standard", "file")


@dataclass(frozen=True)
class CycleItem:
    """One entry of ``cycles``: a scenario number, a standard name or a file path."""

    kind: str  # scenario | standard | file
    value: str  # "1", "wltc3b", or the file's path (resolved against the spec's directory)
    text: str  # as written in the spec (for messages)

    @property
    def uses_road(self) -> bool:
        """Scenarios and standard cycles run on each road; a file carries its own."""
        return self.kind != "file"


@dataclass(frozen=True)
class VehicleVariant:
    """Overrides of config/vehicle.yaml: ``((dotted key, value), ...)`` sorted by key."""

    overrides: tuple[tuple[str, Any], ...] = ()

    @property
    def label(self) -> str:
        """``base`` or ``key=value, ...`` (values as JSON)."""
        if not self.overrides:
            return "base"
        return ", ".join(f"{k}={json.dumps(v)}" for k, v in self.overrides)

    @property
    def canonical(self) -> str:
        """The overrides as canonical JSON (hash input and cache key)."""
        return json.dumps(dict(self.overrides), sort_keys=True, separators=(",", ":"))


@dataclass(frozen=True)
class SweepSpec:
    cycles: tuple[CycleItem, ...]
    roads: tuple[str, ...]
    strategies: tuple[str, ...]
    horizons: tuple[float, ...]
    seeds: tuple[int, ...]  # seed indices (evaluate's k: base seed + k·SEED_STRIDE)
    vehicles: tuple[VehicleVariant, ...]
    data: dict[str, Any]  # the spec as written (for the report)
    path: Path | None = None
    route: Path | None = None  # the route preview of every cycle (None: each one's own road)

    @property
    def n_vehicles(self) -> int:
        return len(self.vehicles)


# --- vehicle overrides --------------------------------------------------------------------
def _lookup(data: dict[str, Any], dotted: str, where: str) -> tuple[dict[str, Any], str]:
    """The mapping holding the leaf ``dotted`` in ``data`` and the leaf's name."""
    parts = dotted.split(".")
    if any(not p for p in parts):
        raise ValueError(f"{where}: bad key {dotted!r} (expected section.key)")
    node: Any = data
    for i, part in enumerate(parts):
        if not isinstance(node, dict) or part not in node:
            at = ".".join(parts[:i]) or "vehicle.yaml"
            keys = ", ".join(sorted(node)) if isinstance(node, dict) else "none (not a section)"
            hint = ""
            if dotted == "body.mass":
                hint = (
                    "; the mass is built up by eq. 12 from the mass section "
                    "(mass.equivalent_inertia_mass, k1..k3) and the ratings"
                )
            raise ValueError(
                f"{where}: unknown key {dotted!r}: {at} has no {part!r} (its keys: {keys}){hint}"
            )
        if i < len(parts) - 1:
            node = node[part]
    if isinstance(node[parts[-1]], dict):
        raise ValueError(f"{where}: {dotted!r} is a section; override its keys one by one")
    return node, parts[-1]


def base_vehicle_data() -> dict[str, Any]:
    """config/vehicle.yaml as a mapping."""
    return load_yaml("vehicle")


def vehicle_data(variant: VehicleVariant, base: dict[str, Any] | None = None) -> dict[str, Any]:
    """config/vehicle.yaml (or ``base``) with the variant's overrides applied (a copy)."""
    data = copy.deepcopy(base if base is not None else base_vehicle_data())
    for key, value in variant.overrides:
        node, leaf = _lookup(data, key, f"vehicle override {key}")
        node[leaf] = copy.deepcopy(value)
    return data


def base_value(dotted: str, base: dict[str, Any] | None = None) -> Any:
    """The value of ``dotted`` in config/vehicle.yaml (or ``base``)."""
    node, leaf = _lookup(base if base is not None else base_vehicle_data(), dotted, dotted)
    return node[leaf]


def _variant(i: int, item: Any, base: dict[str, Any]) -> VehicleVariant:
    from hev_ecms_ros.core.powertrain.params import parse_vehicle_params

    where = f"vehicle[{i}]"
    if item is None:
        item = {}
    if not isinstance(item, dict):
        raise ValueError(f"{where}: expected a mapping of dotted keys to values, got {item!r}")
    for key in item:
        if not isinstance(key, str):
            raise ValueError(f"{where}: keys must be strings like battery.capacity_ah, got {key!r}")
    variant = VehicleVariant(tuple(sorted(item.items())))
    for key, _ in variant.overrides:
        _lookup(base, key, where)  # an unknown key, named with the variant
    data = vehicle_data(variant, base)
    try:
        parse_vehicle_params(data)
    except ValueError as exc:
        msg = f"{where} ({variant.label}): rejected by the vehicle loader: {exc}"
        raise ValueError(msg) from None
    return variant


# --- axes ---------------------------------------------------------------------------------
def _axis(data: dict[str, Any], key: str, default: list[Any]) -> list[Any]:
    value = data.get(key, default)
    if not isinstance(value, list):
        value = [value]
    if not value:
        raise ValueError(f"{key}: empty; give at least one entry or leave the key out")
    seen: list[str] = []
    for v in value:
        text = json.dumps(v, sort_keys=True, default=str)
        if text in seen:
            raise ValueError(f"{key}: {v!r} appears twice")
        seen.append(text)
    return value


def _cycle_item(i: int, item: Any, base_dir: Path) -> CycleItem:
    from hev_ecms_ros.core.cycles import STANDARD_CYCLES
    from hev_ecms_ros.core.scenario import load_scenario_config

    where = f"cycles[{i}]"
    text = json.dumps(item) if not isinstance(item, str) else item
    if isinstance(item, dict):
        if len(item) != 1 or next(iter(item)) not in CYCLE_KINDS:
            raise ValueError(
                f"{where}: expected one of {{scenario: N}}, {{standard: NAME}}, {{file: PATH}}, "
                f"got {item!r}"
            )
        kind, value = next(iter(item.items()))
    elif isinstance(item, bool):
        raise ValueError(f"{where}: expected a scenario number, a cycle name or a file, got {item}")
    elif isinstance(item, int):
        kind, value = "scenario", item
    elif isinstance(item, str) and item.lower() in STANDARD_CYCLES:
        kind, value = "standard", item
    elif isinstance(item, str) and re.fullmatch(r"scenario\s*\d+", item):
        kind, value = "scenario", int(item.removeprefix("scenario"))
    elif isinstance(item, str) and item.strip():
        kind, value = "file", item
    else:
        msg = f"{where}: expected a scenario number, a cycle name or a file, got {item!r}"
        raise ValueError(msg)
    if kind == "scenario":
        configured = sorted(load_scenario_config().scenarios)
        if isinstance(value, bool) or not isinstance(value, int) or value not in configured:
            raise ValueError(f"{where}: unknown scenario {value!r}; configured: {configured}")
        return CycleItem("scenario", str(value), text)
    if kind == "standard":
        if not isinstance(value, str) or value.lower() not in STANDARD_CYCLES:
            raise ValueError(
                f"{where}: unknown standard cycle {value!r}; use one of "
                f"{', '.join(STANDARD_CYCLES)}"
            )
        return CycleItem("standard", value.lower(), text)
    if not isinstance(value, str) or not value.strip():
        raise ValueError(f"{where}: expected a file path, got {value!r}")
    path = Path(value).expanduser()
    path = (path if path.is_absolute() else base_dir / path).resolve()
    if not path.exists():
        raise ValueError(f"{where}: cycle file not found: {path}")
    return CycleItem("file", str(path), text)


def _route(value: Any, base_dir: Path) -> Path:
    if not isinstance(value, str) or not value.strip():
        raise ValueError(f"route: expected the path of a route file (GPX, TCX, CSV), got {value!r}")
    path = Path(value).expanduser()
    path = (path if path.is_absolute() else base_dir / path).resolve()
    if not path.is_file():
        raise ValueError(f"route: route file not found: {path}")
    return path


def _horizon(i: int, h: Any) -> float:
    if isinstance(h, bool) or not isinstance(h, int | float) or not (h >= 2 and h == int(h)):
        raise ValueError(
            f"horizons[{i}]: must be a whole number of seconds >= 2 (the model's dt is 1 s), "
            f"got {h!r}"
        )
    return float(h)


def _check_history(horizons: tuple[float, ...]) -> None:
    """The predictor's window (history_factor·H) must hold its least history."""
    from hev_ecms_ros.core.cycle_predictor import load_predictor_params
    from hev_ecms_ros.core.cycles import MODEL_DT
    from hev_ecms_ros.core.ems.params import load_ecms_params

    factor = load_ecms_params().predictive.history_factor
    least = load_predictor_params().min_history_samples
    for i, h in enumerate(horizons):
        if round(factor * h / MODEL_DT) < least:
            raise ValueError(
                f"horizons[{i}]: H = {h:g} s gives a {factor * h:g} s history window; the "
                f"predictor needs at least {least} samples (predictor.yaml history.min_samples, "
                f"ecms.yaml predictive.history_factor {factor:g})"
            )


def _seeds(value: Any) -> tuple[int, ...]:
    if isinstance(value, int) and not isinstance(value, bool):
        if value < 1:
            raise ValueError(f"seeds: a count K must be >= 1, got {value}")
        return tuple(range(value))
    if isinstance(value, list):
        if not value:
            raise ValueError("seeds: empty; give K or a list of seed indices")
        for i, s in enumerate(value):
            if isinstance(s, bool) or not isinstance(s, int) or s < 0:
                raise ValueError(f"seeds[{i}]: a seed index must be an integer >= 0, got {s!r}")
        for s in value:
            if value.count(s) > 1:
                raise ValueError(f"seeds: {s} appears twice")
        return tuple(value)
    raise ValueError(f"seeds: expected a count K or a list of seed indices, got {value!r}")


def parse_spec(data: Any, base_dir: str | Path = ".", path: Path | None = None) -> SweepSpec:
    """Check a spec mapping (module docstring); ValueError naming the key otherwise."""
    from hev_ecms_ros.core.evaluate import SEED_STRIDE
    from hev_ecms_ros.core.scenario import check_road
    from hev_ecms_ros.core.strategies import get_strategy, strategy_names

    if not isinstance(data, dict):
        got = type(data).__name__
        raise ValueError(f"expected a mapping with keys {', '.join(KEYS)}, got {got}")
    unknown = sorted(str(k) for k in data if k not in KEYS)
    if unknown:
        raise ValueError(f"unknown key(s) {', '.join(unknown)}; the keys are {', '.join(KEYS)}")
    if "cycles" not in data:
        raise ValueError("cycles: missing; list scenario numbers, standard names or files")
    base = Path(base_dir)
    cycles = tuple(_cycle_item(i, c, base) for i, c in enumerate(_axis(data, "cycles", [])))
    if len({c.value for c in cycles if c.kind == "file"}) < sum(c.kind == "file" for c in cycles):
        raise ValueError("cycles: a file appears twice")
    roads = []
    for i, r in enumerate(_axis(data, "roads", ["flat"])):
        try:
            roads.append(check_road(r))
        except ValueError as exc:
            raise ValueError(f"roads[{i}]: {exc}") from None
    names = data.get("strategies", "all")
    names = list(strategy_names()) if names == "all" else _axis(data, "strategies", [])
    for i, n in enumerate(names):
        try:
            get_strategy(n)
        except ValueError as exc:
            raise ValueError(f"strategies[{i}]: {exc}") from None
    horizons = tuple(_horizon(i, h) for i, h in enumerate(_axis(data, "horizons", [900])))
    if any(get_strategy(n).uses_horizon for n in names):
        _check_history(horizons)
    seeds = _seeds(data.get("seeds", 1))
    if max(seeds) >= 2**31 // SEED_STRIDE:
        raise ValueError(f"seeds: seed index {max(seeds)} too large")
    base_vehicle = base_vehicle_data()
    vehicles = tuple(
        _variant(i, v, base_vehicle) for i, v in enumerate(_axis(data, "vehicle", [{}]))
    )
    return SweepSpec(
        cycles=cycles,
        roads=tuple(roads),
        strategies=tuple(names),
        horizons=horizons,
        seeds=seeds,
        vehicles=vehicles,
        data=data,
        path=path,
        route=None if data.get("route") is None else _route(data["route"], base),
    )


def load_spec(path: str | Path) -> SweepSpec:
    """Read and check ``path`` (files in it are relative to its directory)."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"sweep spec not found: {p}")
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise ValueError(f"{p}: not valid YAML: {exc}") from None
    try:
        return parse_spec(data, p.parent, p)
    except ValueError as exc:
        raise ValueError(f"{p}: {exc}") from None
