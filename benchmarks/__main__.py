"""Run every benchmark: ``python -m benchmarks [NAME ...]``
(names: predictor, ecms, kernels, lookahead, graph, sweep, import), or one with its options:
``python -m benchmarks soak [--hours 24]`` (the soak runs for minutes: only when named),
``python -m benchmarks live [--rates 1 5 10] [--seconds 60]`` (real time: only when named),
``python -m benchmarks stops [--launches 200] [--busy 2] [--executor events|single]`` (hundreds
of launches: only when named),
``python -m benchmarks peerdeath [--trials 16] [--transport graph|udp-loopback]`` (publishes
after a reader's process is gone: only when named),
``python -m benchmarks noisy [--drive NAME] [--before DIR]`` (speeds from noisy 5-10 Hz
positions: 18 imports and simulations, minutes: only when named),
``python -m benchmarks lookahead [--soc-step S] [--n-candidates N]`` (the plan on another SoC grid
or torque grid), ``python -m benchmarks lookahead --plan-steps M ... [--soc-steps S ...]`` (the
study of a coarser plan step and SoC grid).

Each benchmark module exposes ``main() -> None`` (``main(argv)`` when it takes options) and
prints its figures with ratios against a baseline measured in the same run. Nothing here
asserts on time: figures are for reading.
"""

from __future__ import annotations

import importlib
import sys

BENCHMARKS = ["predictor", "ecms", "kernels", "lookahead", "graph", "sweep", "import"]
# long: run only when asked for by name
NAMED_ONLY = ["soak", "live", "stops", "peerdeath", "noisy"]
WITH_OPTIONS = {"soak", "live", "stops", "peerdeath", "lookahead", "noisy"}


def main(argv: list[str]) -> int:
    if argv[:1] in (["-h"], ["--help"]):
        print(__doc__)
        return 0
    cut = next((i for i, a in enumerate(argv) if a.startswith("-")), len(argv))
    names, options = argv[:cut] or BENCHMARKS, argv[cut:]
    if options and (len(names) != 1 or names[0] not in WITH_OPTIONS):
        takers = ", ".join(sorted(WITH_OPTIONS))
        print(f"options {' '.join(options)} go to one benchmark of {takers}")
        return 2
    for name in names:
        if name not in BENCHMARKS + NAMED_ONLY:
            print(f"unknown benchmark {name!r}; choose from {', '.join(BENCHMARKS + NAMED_ONLY)}")
            return 2
        try:
            module = importlib.import_module(f"benchmarks.bench_{name}")
        except ModuleNotFoundError as exc:
            print(f"== {name}: not available ({exc})")
            continue
        print(f"== {name}")
        if name in WITH_OPTIONS:
            module.main(options)
        else:
            module.main()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
