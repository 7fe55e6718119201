"""Run every benchmark: ``python -m benchmarks [NAME ...]``
(names: predictor, ecms, kernels, graph, sweep, import).

Each benchmark module exposes ``main() -> None`` and prints its figures with ratios against a
baseline measured in the same run. Nothing here asserts on time: figures are for reading.
"""

from __future__ import annotations

import importlib
import sys

BENCHMARKS = ["predictor", "ecms", "kernels", "graph", "sweep", "import"]


def main(argv: list[str]) -> int:
    names = argv or BENCHMARKS
    for name in names:
        if name not in BENCHMARKS:
            print(f"unknown benchmark {name!r}; choose from {', '.join(BENCHMARKS)}")
            return 2
        try:
            module = importlib.import_module(f"benchmarks.bench_{name}")
        except ModuleNotFoundError as exc:
            print(f"== {name}: not available ({exc})")
            continue
        print(f"== {name}")
        module.main()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
