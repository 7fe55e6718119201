"""The sweep's outputs: one tidy table, the β̂ updates, a summary and figures.

One row per run (:func:`table_rows`), in the spec's product order: the input columns (cycle,
source, road, the vehicle variant and one ``vehicle.<key>`` column per overridden key with its
value in every variant, strategy, horizon, seed index, predictor base seed), every metric of
``hev-ecms evaluate`` (the same computation: ``evaluate.figure_columns``, joined to the
group's references), then ``status``, ``error``, ``traceback_file``, ``key`` and the timing
columns (:data:`TIMING_COLUMNS`, the only ones that depend on the machine and the worker).

Files: ``sweep.csv``, ``sweep_updates.csv`` (every β̂ update against the oracle),
``summary.csv`` and ``sweep.md`` (summary, failures, spec), figures ``fuel_gap.png`` (SoC-
corrected fuel gap to DP per strategy and cycle), ``terminal_soc.png`` (terminal SoC of every
run), ``beta_hat_error.png`` (|β̂ − oracle| of the comparable updates).
"""

from __future__ import annotations

import json
import statistics
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from hev_ecms_ros.core import evaluate as ev
from hev_ecms_ros.core.report import gap_figure, markdown_table, row_label, write_csv
from hev_ecms_ros.core.sweep.cells import Cell, figures_of
from hev_ecms_ros.core.sweep.run import Plan, SweepRun
from hev_ecms_ros.core.sweep.spec import base_value, base_vehicle_data

TIMING_COLUMNS = ("compute_time_s", "cell_time_s")
SHORT_COLUMNS = (
    "cycle",
    "vehicle",
    "strategy",
    "runs",
    "terminal_soc_pct",
    "soc_corrected_l_per_100km",
    "gap_to_dp_pct",
)
_BLANK = ev.RunFigures("", None, False, None, None, False, 0, 0, 0, 1, 1, 0, 0, 0, (), 0)
FIGURE_KEYS = tuple(ev.figure_columns(_BLANK, None, None, None))


def _ok(rec: dict[str, Any] | None) -> bool:
    return bool(rec and rec.get("status") == "ok")


def in_table(plan: Plan, cell: Cell, records: dict[str, dict[str, Any]]) -> bool:
    """A cell has a row when it has a record and is a reference, a first seed, or a further
    seed of a strategy whose first seed ran stochastic."""
    if cell.key not in records:
        return False
    if cell.reference or plan.first_seed(cell):
        return True
    first = records.get(plan.first_of(cell).key)
    return _ok(first) and bool(first and first["figures"]["stochastic"])


def _value(v: Any) -> Any:
    return json.dumps(v) if isinstance(v, list | dict) else v


def table_rows(plan: Plan, records: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """The tidy table (module docstring)."""
    spec = plan.spec
    base = base_vehicle_data()
    keys = sorted({k for v in spec.vehicles for k, _ in v.overrides})
    refs: dict[tuple[str, int, str], dict[str, Any]] = {
        (c.case, c.vehicle, c.strategy): records[c.key]
        for c in plan.cells
        if c.reference and _ok(records.get(c.key))
    }
    rows = []
    for cell in plan.cells:
        if not in_table(plan, cell, records):
            continue
        rec = records[cell.key]
        case = plan.cases[cell.case]
        if case.cycle is not None:
            head = ev.case_columns(case.cycle)
        else:
            head = {
                "cycle": case.label,
                "source": f"{case.item.kind} {case.item.value}",
                "road": case.road,
                "samples": "",
                "duration_s": "",
                "distance_km": "",
                "dt_s": "",
            }
        variant = spec.vehicles[cell.vehicle]
        given = dict(variant.overrides)
        head["vehicle"] = variant.label
        for k in keys:
            head[f"vehicle.{k}"] = _value(given[k] if k in given else base_value(k, base))
        if _ok(rec):
            f = figures_of(rec)
            opt = refs.get((cell.case, cell.vehicle, "ecms-opt"))
            dp = refs.get((cell.case, cell.vehicle, "dp"))
            kg = opt.get("kg_per_soc") if opt else None
            body = ev.figure_columns(
                f,
                figures_of(opt) if opt else None,
                figures_of(dp) if dp else None,
                kg,
            )
            initial: float | str = round(100 * f.soc_initial, 4)
        else:
            body = dict.fromkeys(FIGURE_KEYS, "")
            body |= {
                "strategy": cell.strategy,
                "horizon_s": cell.horizon_s if cell.horizon_s is not None else "",
                "seed_index": cell.seed_index if cell.seed_index is not None else "",
                "reference": cell.reference,
                "stochastic": "",
            }
            initial = ""
        timing = {k: body.pop(k, "") for k in TIMING_COLUMNS}
        row = {**head, **body, "initial_soc_pct": initial}
        row |= {
            "status": rec["status"],
            "error": rec.get("error", ""),
            "traceback_file": rec.get("traceback_file", ""),
            "key": cell.key,
            "compute_time_s": timing["compute_time_s"],
            "cell_time_s": round(float(rec.get("cell_time_s", 0.0)), 3),
        }
        rows.append(row)
    return rows


def updates_rows(plan: Plan, records: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """Every β̂ update of every ok run in the table (``evaluate.update_rows`` + vehicle, key)."""
    out = []
    for cell in plan.cells:
        rec = records.get(cell.key)
        if not _ok(rec) or not in_table(plan, cell, records):
            continue
        assert rec is not None
        label = plan.spec.vehicles[cell.vehicle].label
        for u in rec.get("updates", []):
            out.append({"cycle": u["cycle"], "vehicle": label, **u, "key": cell.key})
    return out


def _group_label(row: dict[str, Any], several_vehicles: bool) -> str:
    return f"{row['cycle']}\n{row['vehicle']}" if several_vehicles else str(row["cycle"])


def colours(rows: Sequence[dict[str, Any]]) -> dict[str, str]:
    """One colour per strategy label, as ``report.gap_figure`` assigns them (dp last)."""
    labels = list(dict.fromkeys(row_label(r) for r in rows if r["strategy"] != "dp"))
    if any(r["strategy"] == "dp" for r in rows):
        labels.append("dp")
    return {name: f"C{i % 10}" for i, name in enumerate(labels)}


def soc_spread_figure(rows: Sequence[dict[str, Any]], several: bool, path: Path) -> Path:
    """Terminal SoC of every run per cycle (× vehicle) and strategy: one dot per seed."""
    from hev_ecms_ros.core.report import _pyplot

    plt = _pyplot()
    groups = list(dict.fromkeys(_group_label(r, several) for r in rows))
    colour = colours(rows)
    labels = list(colour)
    fig, ax = plt.subplots(figsize=(max(6.0, 0.5 * len(groups) * max(1, len(labels)) / 2), 4.0))
    width = 0.8 / max(1, len(labels))
    for j, name in enumerate(labels):
        xs, ys = [], []
        for i, g in enumerate(groups):
            vals = [
                float(r["terminal_soc_pct"])
                for r in rows
                if _group_label(r, several) == g and row_label(r) == name
            ]
            xs += [i + (j - (len(labels) - 1) / 2) * width] * len(vals)
            ys += vals
        ax.plot(xs, ys, "o", ms=3.5, alpha=0.75, color=colour[name], label=name)
    initial = sorted({float(r["initial_soc_pct"]) for r in rows})
    for s in initial:
        ax.axhline(s, color="grey", lw=0.6, ls="--")
    ax.set_xticks(range(len(groups)), groups, rotation=20, fontsize=7)
    ax.set_ylabel("terminal SoC (%)")
    ax.set_title("terminal SoC of every run (dashed: initial SoC)", fontsize=9)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def beta_hat_figure(
    updates: Sequence[dict[str, Any]], several: bool, path: Path, colour: dict[str, str]
) -> Path | None:
    """|β̂ − oracle| in % of the comparable updates per cycle (× vehicle) and strategy (box =
    quartiles, whiskers 1.5 IQR, every update pooled over the seeds); None without any."""
    counted = [u for u in updates if u["counted"] is True]
    if not counted:
        return None
    from hev_ecms_ros.core.report import _pyplot

    plt = _pyplot()
    groups = list(dict.fromkeys(_group_label(u, several) for u in counted))
    labels = list(dict.fromkeys(str(u["strategy"]) for u in counted))
    fig, ax = plt.subplots(figsize=(max(6.0, 0.6 * len(groups) * max(1, len(labels))), 4.0))
    width = 0.8 / max(1, len(labels))
    handles = []
    for j, name in enumerate(labels):
        data, pos = [], []
        for i, g in enumerate(groups):
            vals = [
                abs(float(u["error_pct"]))
                for u in counted
                if _group_label(u, several) == g and u["strategy"] == name
            ]
            if vals:
                data.append(vals)
                pos.append(i + (j - (len(labels) - 1) / 2) * width)
        bp = ax.boxplot(
            data,
            positions=pos,
            widths=width * 0.9,
            patch_artist=True,
            manage_ticks=False,
            boxprops={"facecolor": colour.get(name, "C9"), "alpha": 0.6},
            medianprops={"color": "k"},
            flierprops={"markersize": 2},
        )
        handles.append((bp["boxes"][0], name))
    ax.set_xticks(range(len(groups)), groups, rotation=20, fontsize=7)
    ax.set_ylabel("|β̂ − oracle β̂| (%)")
    ax.set_title("β̂ against the oracle (true next H s), comparable updates", fontsize=9)
    ax.legend([h for h, _ in handles], [n for _, n in handles], fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def summary_rows(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per cycle × vehicle × strategy × horizon over the ok runs (``evaluate.summary_rows``),
    with the failed runs counted."""
    ok = [r for r in rows if r["status"] == "ok"]
    out = ev.summary_rows(ok, by=("vehicle",))
    failed: dict[tuple[Any, ...], int] = {}
    for r in rows:
        if r["status"] != "ok":
            k = (r["cycle"], r["vehicle"], row_label(r))
            failed[k] = failed.get(k, 0) + 1
    for s in out:
        s["failed"] = failed.pop((s["cycle"], s["vehicle"], s["strategy"]), 0)
    for (cycle, vehicle, label), n in failed.items():  # groups without any ok run
        out.append({"cycle": cycle, "vehicle": vehicle, "strategy": label, "runs": 0, "failed": n})
    return out


def write_outputs(run: SweepRun, out: Path) -> list[Path]:
    """Write the files of the module docstring; return them."""
    plan = run.plan
    rows = table_rows(plan, run.records)
    updates = updates_rows(plan, run.records)
    summary = summary_rows(rows)
    written = [write_csv(rows, out / "sweep.csv")] if rows else []
    if updates:
        written.append(write_csv(updates, out / "sweep_updates.csv"))
    if summary:
        written.append(write_csv(summary, out / "summary.csv"))
    ok = [r for r in rows if r["status"] == "ok"]
    several = plan.spec.n_vehicles > 1
    with_gap = [r for r in ok if r["gap_to_dp_pct"] != ""]
    if with_gap:
        fig_rows = [{**r, "cycle": _group_label(r, several)} for r in with_gap]
        written.append(gap_figure(fig_rows, out / "fuel_gap.png"))
    if ok:
        written.append(soc_spread_figure(ok, several, out / "terminal_soc.png"))
    fig = beta_hat_figure(updates, several, out / "beta_hat_error.png", colours(ok))
    if fig is not None:
        written.append(fig)
    md_path = out / "sweep.md"
    md_path.write_text(_markdown(run, rows, summary, written), encoding="utf-8")
    return [md_path, *written]


def _markdown(
    run: SweepRun,
    rows: Sequence[dict[str, Any]],
    summary: Sequence[dict[str, Any]],
    files: Sequence[Path],
) -> str:
    plan = run.plan
    failed = [r for r in rows if r["status"] != "ok"]
    n_ok = len(rows) - len(failed)
    counted = [
        float(r["beta_hat_abs_err_mean_pct"])
        for r in rows
        if r["status"] == "ok" and r["beta_hat_abs_err_mean_pct"] != ""
    ]
    lines = [
        "# hev-ecms sweep",
        "",
        f"{len(rows)} runs in the table: {n_ok} ok, {len(failed)} failed; this invocation ran "
        f"{run.ran} cell(s) and found {run.skipped} done before, in {run.wall_time_s:.1f} s "
        f"wall. Configuration sha256 {plan.config_sha[:16]}.",
        "",
        "Metrics as `hev-ecms evaluate` computes them (docs/evaluate.md): SoC-corrected fuel, "
        "gaps to the β_opt (`ecms-opt`) and DP references of the same cycle, road and vehicle "
        "(run once per group and joined), β̂ error against the oracle over the comparable "
        "updates. Summary: mean (±std, min…max) over the seeds.",
        "",
    ]
    if counted:
        lines += [
            f"Mean over runs of the per-run mean |β̂ − oracle|: {statistics.fmean(counted):.2f} %"
            f" ({len(counted)} runs with comparable updates).",
            "",
        ]
    lines += ["## Summary", "", markdown_table(summary) if summary else "(no runs)", ""]
    if failed:
        cols = ("cycle", "vehicle", "strategy", "horizon_s", "seed_index", "error")
        fail_rows = [{c: r[c] for c in (*cols, "traceback_file", "key")} for r in failed]
        lines += ["## Failed runs", "", markdown_table(fail_rows), ""]
    if run.notes:
        lines += ["## Notes", "", *[f"- {n}" for n in run.notes], ""]
    lines += ["## Files", "", *[f"- `{f.name}`" for f in files], ""]
    spec_text = yaml.safe_dump(plan.spec.data, sort_keys=False, allow_unicode=True)
    lines += ["## Spec", "", "```yaml", spec_text.rstrip(), "```", ""]
    return "\n".join(lines)
