"""An installed package finds vehicle.yaml and its data files under share/ (setup.py data_files).

setup.py's ``data_files`` are read by running it with ``setuptools.setup`` replaced (no build,
nothing installed into this environment); the listed files are copied into a fresh prefix the
way an installer lays them out, and a copy of the package outside the source tree loads the
vehicle from there.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]

CAPTURE = """
import json, sys, setuptools
setuptools.setup = lambda **kw: print(json.dumps(kw.get("data_files", [])))
sys.argv = ["setup.py"]
exec(open("setup.py").read())
"""


def test_data_files_install_the_vehicle_data_and_the_package_finds_them(tmp_path: Path) -> None:
    res = subprocess.run(
        [sys.executable, "-c", CAPTURE], cwd=REPO, capture_output=True, text=True, timeout=60
    )
    assert res.returncode == 0, res.stderr
    data_files = json.loads(res.stdout.strip().splitlines()[-1])
    prefix = tmp_path / "prefix"
    for target, files in data_files:
        (prefix / target).mkdir(parents=True, exist_ok=True)
        for f in files:
            shutil.copy2(REPO / f, prefix / target)
    share = prefix / "share" / "hev_ecms_ros" / "config"
    for f in (REPO / "config" / "data").iterdir():  # every data file is installed
        assert (share / "data" / f.name).is_file(), f.name
    assert (share / "vehicle.yaml").is_file()
    site = tmp_path / "site"
    shutil.copytree(
        REPO / "hev_ecms_ros", site / "hev_ecms_ros", ignore=shutil.ignore_patterns("__pycache__")
    )
    env = {k: v for k, v in os.environ.items() if k != "HEV_ECMS_CONFIG_DIR"}
    env["PYTHONPATH"] = str(site)
    env["AMENT_PREFIX_PATH"] = str(prefix)
    code = (
        "import hev_ecms_ros\n"
        "from hev_ecms_ros.core.config import config_dir\n"
        "from hev_ecms_ros.core.powertrain import Powertrain\n"
        "pt = Powertrain()\n"
        "print(hev_ecms_ros.__file__)\n"
        "print(config_dir())\n"
        "print(len(pt.params.engine.map_speed), pt.params.battery.cells_in_series)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    module, conf, counts = out.stdout.strip().splitlines()
    assert Path(module).is_relative_to(site)  # the copy, not the source tree
    assert Path(conf) == share
    assert counts == "312 66"
