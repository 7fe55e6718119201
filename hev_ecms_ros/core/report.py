"""Tables (paper Table 2 / Table 3 analogues) and figures (Fig. 9-13 analogues) of offline runs
and of recorded node-graph runs.

Both kinds of run are drawn from one :class:`RunSeries`: :func:`series` makes it from an offline
:class:`ScenarioResult`, ``hev_ecms_ros.recording.GraphRun.series`` from a recording. Tables are
lists of row mappings written as CSV and Markdown (:func:`write_csv`, :func:`markdown_table`).
"""

from __future__ import annotations

import csv
import statistics
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hev_ecms_ros.core.scenario.run import ScenarioResult, litres_per_100km
from hev_ecms_ros.core.types import FloatArray

PAPER_TABLE2 = {  # the paper's improved ECMS is eq. 25 as printed: predictive-paper here
    "ecms-opt": (70.01, 4.41),
    "predictive-paper H=900": (70.07, 4.50),
    "predictive-paper H=450": (69.96, 4.44),
}


def label(r: ScenarioResult) -> str:
    return f"{r.strategy} H={r.horizon_s:g}" if r.horizon_s else r.strategy


def row_label(row: Mapping[str, Any]) -> str:
    """The strategy label of an evaluation row (``evaluate.run_row``: ``predictive H=900``,
    ``aecms``), as :func:`label` of its run."""
    h = row["horizon_s"]
    return f"{row['strategy']} H={h:g}" if h != "" else str(row["strategy"])


def corrected_fuel_kg(r: ScenarioResult, fuel_kg_per_soc: float) -> float:
    """Fuel brought to the initial SoC: fuel − (SoC_T − SoC_0)·fuel_kg_per_soc.

    ``fuel_kg_per_soc`` converts a unit of SoC into fuel; :func:`fuel_kg_per_soc` uses the
    battery energy Q·Voc(SoC_0) weighted by β_opt (the equivalence the conventional ECMS
    itself prices battery energy at) over the LHV. A stated convention, not a physical law.
    """
    return r.fuel_kg - (r.terminal_soc - r.soc_initial) * fuel_kg_per_soc


def corrected_l_per_100km(r: ScenarioResult, fuel_kg_per_soc: float) -> float:
    """:func:`corrected_fuel_kg` in L/100 km over the run's distance."""
    return litres_per_100km(corrected_fuel_kg(r, fuel_kg_per_soc), r.fuel_density, r.distance_m)


def fuel_kg_per_soc(pt: Any, soc0: float, beta_opt: float) -> float:
    """kg of fuel per unit SoC: β_opt · Q[Ah]·3600·Voc(SoC_0) / LHV."""
    from hev_ecms_ros.core.powertrain import battery

    b = pt.params.battery
    voc = float(battery.open_circuit_voltage(b, soc0))
    return float(beta_opt * b.capacity_ah * 3600.0 * voc / pt.params.engine.lower_heating_value)


def table2_rows(
    results: list[ScenarioResult], kg_per_soc: float | None = None
) -> list[dict[str, Any]]:
    """Terminal SoC %, L/100 km, gap to DP and to beta_opt per strategy (raw fuel).

    With ``kg_per_soc`` also the SoC-corrected L/100 km and its gap to β_opt
    (:func:`corrected_fuel_kg`).
    """
    dp = next((r for r in results if r.strategy == "dp"), None)
    opt = next((r for r in results if r.strategy == "ecms-opt"), None)
    rows = []
    for r in results:
        row: dict[str, Any] = {
            "strategy": label(r),
            "terminal_soc_pct": round(100 * r.terminal_soc, 3),
            "fuel_l_per_100km": round(r.fuel_l_per_100km, 3),
            "gap_to_dp_pct": round(r.gap_percent(dp), 2) if dp else float("nan"),
            "gap_to_beta_opt_pct": round(r.gap_percent(opt), 2) if opt else float("nan"),
            "shortfall_samples": r.shortfall_count,
        }
        if kg_per_soc is not None:
            corr = corrected_fuel_kg(r, kg_per_soc)
            row["soc_corrected_l_per_100km"] = round(corrected_l_per_100km(r, kg_per_soc), 3)
            if opt is not None:
                ref = corrected_fuel_kg(opt, kg_per_soc)
                row["corrected_gap_to_beta_opt_pct"] = round(100 * (corr / ref - 1), 2)
        rows.append(row)
    return rows


def table3_rows(results: list[ScenarioResult]) -> list[dict[str, Any]]:
    """SoC % at every update time of every run that follows the update schedule."""
    out: dict[float, dict[str, Any]] = {}
    for r in results:
        if r.horizon_s is None:
            continue
        for e in r.beta_log:
            out.setdefault(e.time, {"time_s": e.time})[label(r)] = round(100 * e.soc, 3)
        out.setdefault(float(r.time[-1]), {"time_s": float(r.time[-1])})[label(r)] = round(
            100 * r.terminal_soc, 3
        )
    return [out[t] for t in sorted(out)]


# --------------------------------------------------------------------------------------------
# tables: rows (mappings) as CSV and Markdown
# --------------------------------------------------------------------------------------------
def _keys(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    keys: list[str] = []
    for row in rows:
        keys += [k for k in row if k not in keys]
    return keys


def write_csv(rows: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """The rows as CSV (header = every key, in first-seen order)."""
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=_keys(rows))
        w.writeheader()
        w.writerows(rows)
    return path


def markdown_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """The rows as a Markdown table (a missing value shows as –)."""
    keys = _keys(rows)
    md = "| " + " | ".join(keys) + " |\n|" + "---|" * len(keys) + "\n"
    for row in rows:
        md += "| " + " | ".join(str(row.get(k, "–")) for k in keys) + " |\n"
    return md


def write_table(rows: list[dict[str, Any]], path_stem: Path) -> str:
    write_csv(rows, path_stem.with_suffix(".csv"))
    md = markdown_table(rows)
    path_stem.with_suffix(".md").write_text(md, encoding="utf-8")
    return md


# --------------------------------------------------------------------------------------------
# one run as the figures draw it
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RunSeries:
    """One run, offline or recorded from the node graph: per-sample values on one time axis
    (nan where a sample has no value) and the β updates."""

    label: str
    time: FloatArray  # s
    speed: FloatArray  # m/s
    soc: FloatArray  # after each sample, 0..1
    beta: FloatArray  # β used for each sample (nan: none, e.g. dp)
    cumulative_fuel: FloatArray  # kg after each sample
    engine_torque: FloatArray  # N·m
    motor_torque: FloatArray  # N·m
    gear: FloatArray
    soc_initial: float
    update_time: FloatArray  # s, the instant of each β update (nan: unknown)
    update_beta: FloatArray  # β after each update
    slope: FloatArray | None = None  # rad, where the run knows it


def series(r: ScenarioResult) -> RunSeries:
    """The :class:`RunSeries` of an offline run."""
    return RunSeries(
        label=label(r),
        time=r.time,
        speed=r.speed,
        soc=r.soc,
        beta=r.beta,
        cumulative_fuel=r.cumulative_fuel,
        engine_torque=r.engine_torque,
        motor_torque=r.motor_torque,
        gear=r.gear,
        soc_initial=r.soc_initial,
        update_time=np.array([e.time for e in r.beta_log], dtype=np.float64),
        update_beta=np.array([e.beta for e in r.beta_log], dtype=np.float64),
    )


def update_rows(s: RunSeries) -> list[dict[str, str]]:
    """One row per β update: index, time (s; ? when unknown), β."""
    return [
        {
            "update": str(i),
            "time (s)": f"{t:.0f}" if np.isfinite(t) else "?",
            "β": f"{b:.5f}",
        }
        for i, (t, b) in enumerate(zip(s.update_time, s.update_beta, strict=True))
    ]


def timeseries_rows(s: RunSeries) -> list[dict[str, str]]:
    """One row per sample: time, speed, slope (when known), SoC, fuel, torques, gear."""
    rows = []
    for k in range(s.time.size):
        row = {"time_s": f"{s.time[k]:.3f}", "speed_mps": f"{s.speed[k]:.6f}"}
        if s.slope is not None:
            row["slope_rad"] = f"{s.slope[k]:.6f}"
        row["soc"] = f"{s.soc[k]:.10f}"
        row["fuel_cumulative_kg"] = f"{s.cumulative_fuel[k]:.9f}"
        row["engine_torque_nm"] = f"{s.engine_torque[k]:.4f}"
        row["motor_torque_nm"] = f"{s.motor_torque[k]:.4f}"
        row["gear"] = f"{s.gear[k]:.0f}"
        rows.append(row)
    return rows


def write_run_results(
    s: RunSeries, quantities: Sequence[tuple[str, str]], out: Path, title: str
) -> list[Path]:
    """The results of one run into ``out``: results.csv and results.md (the ``quantities``
    (name, value) and the β updates), timeseries.csv, and the figures graph_run.png (speed,
    SoC, β, fuel over time, titled ``title``) and torque_split.png."""
    out.mkdir(parents=True, exist_ok=True)
    rows = [{"quantity": k, "value": v} for k, v in quantities]
    betas = [{"quantity": f"beta_{i}", "value": f"{b:.6f}"} for i, b in enumerate(s.update_beta)]
    written = [write_csv(rows + betas, out / "results.csv")]
    md = markdown_table(rows) + "\n" + markdown_table(update_rows(s))
    (out / "results.md").write_text(md, encoding="utf-8")
    written.append(out / "results.md")
    written.append(write_csv(timeseries_rows(s), out / "timeseries.csv"))
    written.append(run_figure(s, title, out / "graph_run.png"))
    written.append(torque_figure(s, out / "torque_split.png"))
    return written


# --------------------------------------------------------------------------------------------
# figures
# --------------------------------------------------------------------------------------------
def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _plot_beta(ax: Any, s: RunSeries, **style: Any) -> None:
    """β over time, held from each sample to the next."""
    ax.step(s.time, s.beta, where="post", **style)
    ax.set_ylabel("β (-)")


def _plot_soc(ax: Any, s: RunSeries, **style: Any) -> None:
    ax.plot(s.time, 100 * s.soc, **style)
    ax.set_ylabel("SoC (%)")


def _save(fig: Any, path: Path) -> Path:
    """Lay out, write (110 dpi) and close a figure; returns ``path``."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _pyplot().close(fig)
    return path


def figures(results: list[ScenarioResult], out: Path, tag: str) -> list[Path]:
    plt = _pyplot()
    runs = [series(r) for r in results]
    paths = []
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for r, s in zip(results, runs, strict=True):
        if r.strategy != "dp" and np.any(np.isfinite(s.beta)):
            _plot_beta(ax, s, label=s.label)
    ax.set_xlabel("time (s)")
    ax.legend()
    paths.append(_save(fig, out / f"beta_{tag}.png"))
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for s in runs:
        _plot_soc(ax, s, label=s.label, lw=1)
    ax.set_xlabel("time (s)")
    ax.legend()
    paths.append(_save(fig, out / f"soc_{tag}.png"))
    for r in results:
        # Fig. 9 analogue: the first update that predicts from observed driving (t > 0)
        kept = [e for e in r.beta_log if e.prediction is not None and e.history is not None]
        e = next((e for e in kept if e.time > 0), kept[0] if kept else None)
        if e is not None and e.history is not None and e.prediction is not None:
            h, pr = e.history, e.prediction
            t_hist = h.time - h.time[-1] + e.time - h.dt  # history ends just before the update
            t_pred = pr.time - pr.time[0] + e.time
            fig, ax = plt.subplots(figsize=(8, 3.5))
            ax.plot(t_hist, h.speed * 3.6, label="history (observed + prior)")
            ax.plot(t_pred, pr.speed * 3.6, label=f"prediction (valid={e.valid})")
            ax.set_xlabel("time (s)")
            ax.set_ylabel("speed (km/h)")
            ax.set_title(f"{label(r)}: update at {e.time:.0f} s")
            ax.legend()
            paths.append(_save(fig, out / f"prediction_{tag}_{label(r).replace(' ', '_')}.png"))
    return paths


def run_figure(s: RunSeries, title: str, path: Path) -> Path:
    """Speed, SoC (initial SoC dashed), β and cumulative fuel of one run over time."""
    plt = _pyplot()
    fig: Any
    fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    axes[0].plot(s.time, s.speed * 3.6, lw=0.7)
    axes[0].set_ylabel("speed (km/h)")
    _plot_soc(axes[1], s, lw=0.9)
    axes[1].axhline(100 * s.soc_initial, color="grey", lw=0.6, ls="--")
    _plot_beta(axes[2], s)
    axes[3].plot(s.time, 1000 * s.cumulative_fuel, lw=0.9)
    axes[3].set_ylabel("fuel (g)")
    axes[3].set_xlabel("time (s)")
    axes[0].set_title(title)
    return _save(fig, path)


def torque_figure(s: RunSeries, path: Path) -> Path:
    """Engine and motor torque of one run over time."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 3.5))
    ax.plot(s.time, s.engine_torque, lw=0.5, label="engine")
    ax.plot(s.time, s.motor_torque, lw=0.5, label="motor")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("torque (N·m)")
    ax.legend(loc="upper right")
    return _save(fig, path)


def beta_sensitivity(
    pt: Any, cycle: Any, soc0: float, betas: Any, n_candidates: int = 61
) -> tuple[Any, Any, Any]:
    """Terminal SoC, fuel (kg) and minimum SoC of fixed-β ECMS over ``betas`` (diagnostic)."""
    from hev_ecms_ros.core.ems import build_candidates, simulate_fixed_beta

    d = pt.demand(cycle.speed, cycle.accel, cycle.slope)
    cands = build_candidates(pt, d.shaft_speed, d.shaft_torque, n_candidates)
    end, fuel, low = [], [], []
    for b in betas:
        run = simulate_fixed_beta(pt, d, soc0, float(b), candidates=cands)
        end.append(run.terminal_soc)
        fuel.append(float(np.sum(np.asarray(run.result.fuel_rate)) * cycle.dt))
        low.append(float(np.min(run.soc)))
    return np.asarray(end), np.asarray(fuel), np.asarray(low)


def sensitivity_figure(rows: list[tuple[str, Any, Any]], path: Path) -> Path:
    """Terminal SoC over β for several cycles (one line each: label, betas, terminal SoC)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for name, betas, end in rows:
        ax.plot(betas, 100 * np.asarray(end), marker=".", label=name)
    ax.axhline(70.0, color="k", lw=0.5)
    ax.set_xlabel("fixed β (-)")
    ax.set_ylabel("terminal SoC (%)")
    ax.legend()
    return _save(fig, path)


def soc_figure(runs: Sequence[tuple[str, ScenarioResult]], title: str, path: Path) -> Path:
    """SoC over time of labelled runs on one cycle (runs of one label, e.g. the seeds of a
    strategy, in one colour; the first run's initial SoC dashed)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.6))
    colours: dict[str, Any] = {}
    for name, result in runs:
        first = name not in colours
        style: dict[str, Any] = {"lw": 0.9 if first else 0.6, "alpha": 1.0 if first else 0.6}
        if not first:
            style["color"] = colours[name]
        (line,) = ax.plot(result.time, 100 * result.soc, label=name if first else None, **style)
        colours.setdefault(name, line.get_color())
    ax.axhline(100 * runs[0][1].soc_initial, color="grey", lw=0.6, ls="--")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("SoC (%)")
    ax.set_title(title)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def gap_figure(rows: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """SoC-corrected fuel gap to DP per cycle and strategy (evaluation rows, ``evaluate.run_row``):
    mean bar, min…max whisker."""
    plt = _pyplot()
    cycles = list(dict.fromkeys(r["cycle"] for r in rows))
    labels = list(dict.fromkeys(row_label(r) for r in rows if r["strategy"] != "dp"))
    fig, ax = plt.subplots(figsize=(max(6.0, 1.2 * len(cycles) * max(1, len(labels)) / 3), 3.8))
    width = 0.8 / max(1, len(labels))
    for j, name in enumerate(labels):
        xs, means, lo, hi = [], [], [], []
        for i, cyc in enumerate(cycles):
            vals = [
                float(r["gap_to_dp_pct"])
                for r in rows
                if r["cycle"] == cyc and row_label(r) == name
            ]
            if vals:
                m = statistics.fmean(vals)
                xs.append(i + (j - (len(labels) - 1) / 2) * width)
                means.append(m)
                lo.append(m - min(vals))
                hi.append(max(vals) - m)
        ax.bar(xs, means, width, yerr=[lo, hi], capsize=2, label=name)
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xticks(range(len(cycles)), cycles, rotation=20, fontsize=7)
    ax.set_ylabel("SoC-corrected fuel gap to DP (%)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
