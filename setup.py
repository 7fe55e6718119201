"""ament_python package definition (works with `colcon build` and with `pip install`)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "hev_ecms_ros"

# Every node is its own executable: `ros2 run hev_ecms_ros <node>`.
NODES = [
    "replay_node",
    "history_node",
    "predictor_node",
    "ecms_node",
    "plant_node",
    "recorder_node",
]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "benchmarks", "tools"]),
    package_data={f"{PACKAGE}.core.cycles": ["data/*.csv"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", [*glob("config/*.yaml"), *glob("config/*.xml")]),
        (
            f"share/{PACKAGE}/config/data",
            [*glob("config/data/*.csv"), *glob("config/data/*.md"), *glob("config/data/*.txt")],
        ),
        (
            f"share/{PACKAGE}/config/routes",
            [*glob("config/routes/*.csv"), *glob("config/routes/*.md")],
        ),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="hev_ecms_ros developers",
    maintainer_email="dev@hev-ecms-ros.invalid",
    description="Driving-cycle prediction and predictive ECMS for HEVs (ROS 2 Jazzy).",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={
        # through nodes/entry.py: signals are set up before the node module's heavy imports
        "console_scripts": [f"{n} = {PACKAGE}.nodes.entry:{n}" for n in NODES]
        + [f"foxglove_bridge = {PACKAGE}.nodes.entry:foxglove_bridge"]
        + ["hev-ecms = hev_ecms_ros.cli:main"],
    },
)
