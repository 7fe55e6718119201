"""The numerical core must import and work on a machine without ROS 2."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

CORE = Path(__file__).resolve().parents[2] / "hev_ecms_ros" / "core"

# A child interpreter in which every ROS 2 Python package is unimportable.
BLOCK_ROS = textwrap.dedent(
    """
    import importlib.abc, sys
    BLOCKED = ("rclpy", "rosidl_runtime_py", "std_msgs", "sensor_msgs", "geometry_msgs",
               "diagnostic_msgs", "rosgraph_msgs", "builtin_interfaces")
    class Blocker(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in BLOCKED:
                raise ModuleNotFoundError(f"No module named {name!r} (blocked by test)")
            return None
    sys.meta_path.insert(0, Blocker())
    """
)


def _core_modules() -> list[str]:
    mods = []
    for path in sorted(CORE.rglob("*.py")):
        rel = path.relative_to(CORE.parents[1]).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods.append(".".join(parts))
    return mods


def test_core_sources_import_only_the_core_and_never_ros() -> None:
    """Every import of every core file (ast): no rclpy or message package, and nothing of the
    package outside hev_ecms_ros.core (no nodes, codec, bag, launcher)."""
    from test.test_layering import core_offenders

    files = sorted(CORE.rglob("*.py"))
    assert len(files) > 30
    bad = {str(p.relative_to(CORE)): core_offenders(p.read_text(encoding="utf-8")) for p in files}
    assert {k: v for k, v in bad.items() if v} == {}


@pytest.mark.slow
def test_core_imports_and_runs_with_rclpy_blocked() -> None:
    modules = _core_modules()
    for m in ("cycles", "ems", "onboard", "strategies", "scenario", "powertrain.plant"):
        assert f"hev_ecms_ros.core.{m}" in modules, m
    code = BLOCK_ROS + textwrap.dedent(
        f"""
        import importlib
        try:
            import rclpy  # noqa: F401
        except ModuleNotFoundError:
            pass
        else:
            raise SystemExit("blocker failed: rclpy imported")
        for m in {modules!r}:
            importlib.import_module(m)
        import numpy as np
        from hev_ecms_ros.core.cycles import DriveCycle, repeat
        c = repeat(DriveCycle("t", np.arange(4.0), np.array([0.0, 1.0, 2.0, 0.0])), 2)
        assert c.duration == 6.0, c.duration
        print("core-ok", len(sys.modules))
        """
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "core-ok" in proc.stdout


@pytest.mark.slow
def test_onboard_steps_and_codec_import_without_scipy() -> None:
    """The history, ecms and plant nodes import core.onboard and codec but never smooth, build a
    transition table or fit a road: scipy (~0.1 s per process at start-up) is imported only where
    it is used, so it is absent after these imports and present once a cycle is smoothed."""
    code = textwrap.dedent(
        """
        import sys
        import numpy as np
        import hev_ecms_ros.codec, hev_ecms_ros.core.onboard  # noqa: F401
        before = "scipy" in sys.modules
        from hev_ecms_ros.core.smoothing import smoothing_matrix
        smoothing_matrix(10, 3)
        print(before, "scipy" in sys.modules)
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True"]
