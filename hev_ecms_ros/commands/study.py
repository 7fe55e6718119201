"""`hev-ecms study compression`: the compression study of paper section 2.2 (Fig. 4-7).

Writes ``compression_generations.csv`` (one row per generation), ``compression_summary.csv``
(one row per mode and L) and PNG figures into ``--out``; prints a summary table on stdout and
a progress bar on stderr.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import sys
from pathlib import Path
from typing import Any

KMH = 3.6


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "study",
        help="studies of the predictor (compression study, paper section 2.2)",
        description="Studies of the driving-cycle predictor.",
    )
    sub = p.add_subparsers(dest="study", metavar="STUDY")
    c = sub.add_parser(
        "compression",
        help="generated-length study (paper Fig. 4-7)",
        description="Generate cycles of every length L of eq. 10 from the database cycle and "
        "compare their statistics with the database (paper section 2.2).",
    )
    c.add_argument("--generations", type=int, default=None, help="per L (default: config, 200)")
    c.add_argument(
        "--out",
        type=Path,
        default=Path("docs/figures/compression"),
        help="output dir (default docs/figures/compression: the committed figures)",
    )
    c.add_argument("--seed", type=int, default=None, help="generation seed (default: config)")
    c.add_argument(
        "--modes",
        default="precise,integrated",
        help="comma-separated velocity modes (default: precise,integrated)",
    )
    c.add_argument("--predictor", default=None, help="predictor YAML (default: config)")
    c.add_argument("--no-figures", action="store_true", help="CSV and table only")
    c.set_defaults(func=run_compression)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


class _Progress:
    def __init__(self, stream: Any = None, width: int = 30) -> None:
        # sys.stderr is looked up now, not at import time (it may have been replaced since).
        self.stream, self.width = stream if stream is not None else sys.stderr, width

    def __call__(self, done: int, total: int, label: str) -> None:
        filled = round(self.width * done / total)
        bar = "#" * filled + "-" * (self.width - filled)
        end = "\n" if done == total else ""
        self.stream.write(f"\r[{bar}] {done}/{total} {label:<22}{end}")
        self.stream.flush()


def format_summary(result: Any) -> str:
    """Median relative differences (%), share within 10 %, valid share and 100 km/h share."""
    head = (
        f"{'mode':<10} {'L s':>5} {'med std%':>8} {'med max%':>8} {'med MTF%':>8} "
        f"{'med mean%':>9} {'std<=10%':>8} {'max<=10%':>8} {'valid%':>6} {'>=100kmh%':>9}"
    )
    lines = [head, "-" * len(head)]
    for s in result.summaries:
        lines.append(
            f"{s.mode:<10} {s.length_s:>5} {100 * s.median['std_speed']:>8.1f} "
            f"{100 * s.median['max_speed']:>8.1f} {100 * s.median['mtf']:>8.1f} "
            f"{100 * s.median['mean_speed']:>9.1f} {100 * s.within_10pct['std_speed']:>8.0f} "
            f"{100 * s.within_10pct['max_speed']:>8.0f} {100 * s.valid_share:>6.1f} "
            f"{100 * s.reach_100kmh_share:>9.1f}"
        )
    return "\n".join(lines)


def write_csv(result: Any, out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    rows = result.rows()
    gen_path = out / "compression_generations.csv"
    with gen_path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    sum_path = out / "compression_summary.csv"
    with sum_path.open("w", newline="", encoding="utf-8") as fh:
        w2 = csv.writer(fh)
        crit = ["mtf", "mean_speed", "max_speed", "std_speed"]
        w2.writerow(
            ["mode", "length_s"]
            + [f"median_{c}" for c in crit]
            + [f"q25_{c}" for c in crit]
            + [f"q75_{c}" for c in crit]
            + [f"within10_{c}" for c in crit]
            + ["valid_share", "reach_100kmh_share", "fallback_steps"]
        )
        for s in result.summaries:
            w2.writerow(
                [s.mode, s.length_s]
                + [f"{s.median[c]:.6f}" for c in crit]
                + [f"{s.q25[c]:.6f}" for c in crit]
                + [f"{s.q75[c]:.6f}" for c in crit]
                + [f"{s.within_10pct[c]:.4f}" for c in crit]
                + [f"{s.valid_share:.4f}", f"{s.reach_100kmh_share:.4f}", f"{s.fallback_steps:.3f}"]
            )
    return [gen_path, sum_path]


def write_figures(result: Any, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    lengths = list(result.params.lengths_s)
    crit_index = {"std_speed": 3, "max_speed": 2, "mtf": 0, "mean_speed": 1}
    figs = [
        ("fig5_std_speed.png", "std_speed", "relative difference of speed std (Fig. 5)"),
        ("fig6_max_speed.png", "max_speed", "relative difference of max speed (Fig. 6)"),
        ("mtf.png", "mtf", "relative difference of mean tractive force"),
        ("mean_speed.png", "mean_speed", "relative difference of mean speed"),
    ]
    for name, crit, title in figs:
        fig, axes = plt.subplots(
            1, len(result.modes), figsize=(4.2 * len(result.modes), 3.2), sharey=True, dpi=70
        )
        axes = np.atleast_1d(axes)
        for ax, mode in zip(axes, result.modes, strict=True):
            data = [100 * result.relative[(mode, L)][:, crit_index[crit]] for L in lengths]
            ax.boxplot(data, tick_labels=[str(L) for L in lengths], showfliers=False)
            ax.axhline(0, color="k", lw=0.6)
            for y in (-10, 10):
                ax.axhline(y, color="grey", lw=0.5, ls="--")
            ax.set_title(f"{mode}", fontsize=9)
            ax.set_xlabel("L (s)", fontsize=8)
            ax.tick_params(labelsize=6)
        axes[0].set_ylabel("%", fontsize=8)
        fig.suptitle(title, fontsize=9)
        fig.tight_layout()
        path = out / name
        fig.savefig(path)
        plt.close(fig)
        paths.append(path)

    # Fig. 7: typical generations for L = 900, 1440, 1800 next to the database
    db = result.database
    fig, axes = plt.subplots(
        len(result.modes), 1, figsize=(7, 2.4 * len(result.modes)), squeeze=False, dpi=70
    )
    for ax, mode in zip(axes[:, 0], result.modes, strict=True):
        ax.plot(db.time - db.time[0], db.speed * KMH, color="k", lw=0.6, label="database")
        for L in (900, 1440, 1800):
            if (mode, L) in result.typical:
                v = result.typical[(mode, L)]
                ax.plot(np.arange(1, v.size + 1), v * KMH, lw=0.7, label=f"L={L} s")
        ax.set_ylabel("speed (km/h)", fontsize=8)
        ax.set_title(f"typical generations ({mode}; Fig. 7)", fontsize=9)
        ax.legend(fontsize=6, ncol=4)
        ax.tick_params(labelsize=7)
    axes[-1, 0].set_xlabel("time (s)", fontsize=8)
    fig.tight_layout()
    path = out / "fig7_typical.png"
    fig.savefig(path)
    plt.close(fig)
    paths.append(path)

    # Fig. 4: one smoothed generation (speed, acceleration, slope)
    for mode, ex in result.example.items():
        fig, axes = plt.subplots(3, 1, figsize=(7, 5), sharex=True, dpi=70)
        t = np.arange(1, ex["speed"].size + 1)
        axes[0].plot(t, ex["speed"] * KMH, lw=0.7)
        axes[0].set_ylabel("speed (km/h)", fontsize=8)
        axes[1].plot(t, ex["accel"], lw=0.6)
        axes[1].set_ylabel("accel (m/s²)", fontsize=8)
        axes[2].plot(t, np.rad2deg(ex["slope"]), lw=0.7)
        axes[2].set_ylabel("slope (°)", fontsize=8)
        axes[2].set_xlabel("time (s)", fontsize=8)
        for ax in axes:
            ax.tick_params(labelsize=7)
        axes[0].set_title(
            f"smoothed generation, L = {ex['speed'].size} s ({mode}; Fig. 4)", fontsize=9
        )
        fig.tight_layout()
        path = out / f"fig4_example_{mode}.png"
        fig.savefig(path)
        plt.close(fig)
        paths.append(path)
    return paths


def run_compression(args: argparse.Namespace) -> int:
    from hev_ecms_ros.core.cycle_predictor import load_predictor_params
    from hev_ecms_ros.core.powertrain import load_vehicle_params
    from hev_ecms_ros.core.scenario import database_cycle
    from hev_ecms_ros.core.studies import compression_study, load_study_params

    pred = load_predictor_params(args.predictor)
    sp = load_study_params(args.predictor)
    if args.generations is not None:
        if args.generations < 1:
            raise ValueError(f"--generations must be >= 1, got {args.generations}")
        sp = dataclasses.replace(sp, generations=args.generations)
    if args.seed is not None:
        if args.seed < 0:
            raise ValueError(f"--seed must be >= 0, got {args.seed}")
        sp = dataclasses.replace(sp, seed=args.seed)
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    Path(args.out).mkdir(parents=True, exist_ok=True)  # refused before the study, not after
    database = database_cycle()
    body = load_vehicle_params().body
    result = compression_study(database, body, pred, sp, modes=modes, progress=_Progress())
    written = write_csv(result, args.out)
    if not args.no_figures:
        written += write_figures(result, args.out)
    print(
        f"compression study: database {database.name} ({database.n_samples} samples), "
        f"{sp.generations} generations per L, seed {sp.seed}, tolerance {pred.tolerance:.0%}"
    )
    print(format_summary(result))
    print(f"study computation {result.wall_time_s:.2f} s; wrote {len(written)} files to {args.out}")
    return 0
