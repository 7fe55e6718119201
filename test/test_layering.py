"""The layers, read from the sources (ast, every import including the ones inside functions):

* a node file (``nodes/*_node.py``) reaches the core only through the onboard step
  (``hev_ecms_ros.core.onboard``) and messages only through ``codec`` / ``topics``; besides those
  it uses the node helpers (``hev_ecms_ros.nodes.*``), and the replay and recorder nodes the bag
  package. It imports no numerical module (numpy, scipy, math): the numbers live in the core;
* the core imports nothing of the package outside ``hev_ecms_ros.core`` (no nodes, codec, bag)
  and no ROS 2 package: :func:`core_offenders`, applied in test/core/test_core_without_ros.py
  (which also imports the core with ROS blocked).
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "hev_ecms_ros"
NODE_FILES = sorted((PACKAGE / "nodes").glob("*_node.py"))
ROS_PACKAGES = {
    "rclpy",
    "rosidl_runtime_py",
    "std_msgs",
    "sensor_msgs",
    "geometry_msgs",
    "diagnostic_msgs",
    "rosgraph_msgs",
    "builtin_interfaces",
    "rcl_interfaces",
}
NUMERICAL = {"numpy", "scipy", "math", "cmath", "statistics"}
BAG_USERS = {"replay_node", "recorder_node"}


def imported_modules(source: str) -> set[str]:
    """Every module an import statement names; ``from pkg import mod`` also names
    ``pkg.mod`` (it may be a module), relative imports are left out (the package has none:
    :func:`test_the_package_uses_no_relative_import`)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            out.add(node.module)
            out |= {f"{node.module}.{a.name}" for a in node.names}
    return out


def node_offenders(name: str, source: str) -> list[str]:
    """The imports a node file may not make."""
    # the onboard step, the message codec and the graph's tables (topics: names and QoS;
    # graph: who publishes what, and the foreign-data rule on it), all rclpy-free
    allowed = [
        "hev_ecms_ros.core.onboard",
        "hev_ecms_ros.codec",
        "hev_ecms_ros.topics",
        "hev_ecms_ros.graph",
    ]
    if name in BAG_USERS:
        allowed.append("hev_ecms_ros.bag")
    bad = []
    for m in sorted(imported_modules(source)):
        top = m.split(".")[0]
        if top in NUMERICAL:
            bad.append(m)
        elif top == "hev_ecms_ros" and m != "hev_ecms_ros":
            if m.startswith("hev_ecms_ros.nodes."):
                continue
            # ``from hev_ecms_ros.codec import pack_demand`` names hev_ecms_ros.codec.pack_demand
            if not any(m == a or m.startswith(a + ".") for a in allowed):
                bad.append(m)
    return bad


def core_offenders(source: str) -> list[str]:
    bad = []
    for m in sorted(imported_modules(source)):
        top = m.split(".")[0]
        if top in ROS_PACKAGES:
            bad.append(m)
        elif (
            top == "hev_ecms_ros" and m != "hev_ecms_ros" and not m.startswith("hev_ecms_ros.core")
        ):
            bad.append(m)
    return bad


def test_the_checks_catch_what_they_look_for() -> None:
    src = (
        "import numpy as np\n"
        "from hev_ecms_ros import topics\n"
        "def f():\n"
        "    from hev_ecms_ros.core.ems import ecms_step\n"
        "    from hev_ecms_ros.bag.reader import BagReader\n"
        "    from hev_ecms_ros.core.onboard import GnssHistory\n"
        "    from hev_ecms_ros.nodes.runtime import HevNode\n"
    )
    assert node_offenders("plant_node", src) == [
        "hev_ecms_ros.bag.reader",
        "hev_ecms_ros.bag.reader.BagReader",
        "hev_ecms_ros.core.ems",
        "hev_ecms_ros.core.ems.ecms_step",
        "numpy",
    ]
    assert node_offenders("replay_node", src) == [
        "hev_ecms_ros.core.ems",
        "hev_ecms_ros.core.ems.ecms_step",
        "numpy",
    ]
    core_src = (
        "import rclpy\nfrom hev_ecms_ros.codec import x\nfrom hev_ecms_ros.core import cycles\n"
    )
    assert core_offenders(core_src) == ["hev_ecms_ros.codec", "hev_ecms_ros.codec.x", "rclpy"]


def test_node_files_reach_the_core_only_through_the_onboard_step() -> None:
    names = {p.stem for p in NODE_FILES}
    assert {"history_node", "predictor_node", "ecms_node", "plant_node"} <= names
    assert BAG_USERS <= names
    bad = {p.name: node_offenders(p.stem, p.read_text(encoding="utf-8")) for p in NODE_FILES}
    assert {k: v for k, v in bad.items() if v} == {}


def skipped_flag_readers(source: str, function: str | None = None) -> list[int]:
    """Lines of ``source`` (of its function ``function`` only, when given) that read the
    ``SKIPPED`` quality flag themselves."""
    tree: ast.AST = ast.parse(source)
    if function is not None:
        (tree,) = [
            n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef) and n.name == function
        ]
    return sorted(
        n.lineno for n in ast.walk(tree) if isinstance(n, ast.Attribute) and n.attr == "SKIPPED"
    )


def test_the_skipped_sample_rules_are_the_steps_not_their_callers() -> None:
    """What the ecms and plant nodes do with a skipped demand (not split; acknowledged) is the
    steps' rule (``EmsSequencer.add_demand``, ``OnboardPlant.add_demand``): the nodes and the
    offline chain of their steps (``bag.steps.run_bag_steps``) pass the quality bits on and read
    no flag themselves, so the two cannot drift apart."""
    assert skipped_flag_readers("if q & Quality.SKIPPED:\n    pass\n") == [1]
    callers = {
        "ecms_node": (PACKAGE / "nodes" / "ecms_node.py", None),
        "plant_node": (PACKAGE / "nodes" / "plant_node.py", None),
        "run_bag_steps": (PACKAGE / "bag" / "steps.py", "run_bag_steps"),
    }
    found = {
        name: skipped_flag_readers(path.read_text(encoding="utf-8"), fn)
        for name, (path, fn) in callers.items()
    }
    assert {k: v for k, v in found.items() if v} == {}


# --- import cycles ----------------------------------------------------------------------------
def package_modules(package: Path = PACKAGE) -> dict[str, Path]:
    """Every module of the package by its dotted name (a package by its ``__init__``)."""
    out: dict[str, Path] = {}
    for p in sorted(package.rglob("*.py")):
        parts = list(p.relative_to(package.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def import_edges(name: str, source: str, modules: set[str], is_package: bool = False) -> set[str]:
    """The package's modules that ``name`` imports, at module level or inside functions: for
    ``import a.b`` the module a.b; for ``from a.b import x`` the module a.b.x if it is one,
    else a.b (the module that defines x); relative imports resolved against ``name``'s
    package (``is_package``: ``name`` is a package's ``__init__``). A package's ``__init__``
    running before its submodules is not an edge: an import names the module whose code it
    needs."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name in modules}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = name.split(".")
                keep = len(parts) - node.level + (1 if is_package else 0)
                base = ".".join(parts[:keep] + ([node.module] if node.module else []))
            for a in node.names:
                full = f"{base}.{a.name}"
                if full in modules:
                    out.add(full)
                elif base in modules:
                    out.add(base)
    out.discard(name)
    return out


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted: every
    import cycle lies in one of them."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


def test_the_cycle_finder_finds_cycles_also_through_function_level_imports() -> None:
    mods = {"p", "p.a", "p.b", "p.c", "p.d"}
    sources = {
        "p": "from p.a import thing\n",  # the package re-exports a submodule: not a cycle
        "p.a": "import p.b\n",
        "p.b": "def f():\n    from p.c import g\n",  # a function-level import counts
        "p.c": "from p import a\n",  # names the module p.a: the circle a -> b -> c -> a
        "p.d": "from p import thing\nimport os\n",  # p (defines thing): no cycle
    }
    graph = {m: import_edges(m, s, mods, m == "p") for m, s in sources.items()}
    assert graph["p.c"] == {"p.a"} and graph["p.d"] == {"p"}
    assert import_edges("p.d", "from .a import x\nfrom . import c\n", mods) == {"p.a", "p.c"}
    assert import_edges("p", "from .b import y\n", mods, is_package=True) == {"p.b"}
    assert import_cycles(graph) == [["p.a", "p.b", "p.c"]]
    graph["p.b"] = set()
    assert import_cycles(graph) == []


def test_the_package_has_no_import_cycle() -> None:
    modules = package_modules()
    assert {"hev_ecms_ros.core.ems.kernels", "hev_ecms_ros.core.onboard.ems"} <= set(modules)
    names = set(modules)
    graph = {
        m: import_edges(m, p.read_text(encoding="utf-8"), names, p.name == "__init__.py")
        for m, p in modules.items()
    }
    assert import_cycles(graph) == []


def test_the_package_uses_no_relative_import() -> None:
    """The layer checks above read absolute imports only."""
    bad = []
    for p in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.level:
                bad.append(f"{p.relative_to(PACKAGE.parent)}:{node.lineno}")
    assert bad == []
