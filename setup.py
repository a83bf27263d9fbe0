"""Packaging for pneumatic_twins: an ament_python package that also installs with plain pip.

The node executables are listed once, in ``NODES``: each becomes a console script (what ``ros2 run``
starts) and an entry point in the group ``pneumatic_twins.nodes`` (what the embedded runtime and
``pneumatic-twins nodes`` look up).
"""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "pneumatic_twins"

# executable name -> "module:NodeClass"; the module also has main() for ros2 run.
NODES = {
    "aeromovel_atp": "aeromovel_twin.nodes.atp:ATPNode",
    "aeromovel_brake_controller": "aeromovel_twin.nodes.brake_controller:BrakeControllerNode",
    "aeromovel_plant": "aeromovel_twin.nodes.plant:AeromovelPlantNode",
    "aeromovel_sensors": "aeromovel_twin.nodes.sensors:AeromovelSensorsNode",
    "aeromovel_trajectory_controller": "aeromovel_twin.nodes.trajectory_controller:TrajectoryControllerNode",
    "aeromovel_trip_sequencer": "aeromovel_twin.nodes.trip_sequencer:TripSequencerNode",
    "antistall_compressor": "antistall_twin.nodes.compressor:CompressorNode",
    "antistall_plant": "antistall_twin.nodes.plant:AntistallPlantNode",
    "antistall_valve": "antistall_twin.nodes.valve:AntistallValveNode",
    "field_player": "twin_runtime.field.player:BagPlayerNode",
    "recorder": "twin_runtime.bag.recorder_node:RecorderNode",
    "synoptic": "twin_runtime.views.nodes:SynopticNode",
}

# CLI plugins: name -> "module:register", register(subparsers) adds the twin's own subcommands.
CLI_PLUGINS = {
    "antistall": "antistall_twin.cli:register",
    "aeromovel": "aeromovel_twin.cli:register",
    "field": "aeromovel_twin.cli_field:register",
    "replay": "aeromovel_twin.cli_replay:register",
    "calibrate": "aeromovel_twin.cli_calib:register",
    "sweep": "twin_runtime.sweep.cli:register",
    "views": "twin_runtime.views.cli:register",
}

# View profiles: twin name -> "module:PROFILE", what the Foxglove, synoptic and PlotJuggler views
# show of it (twin_runtime.views.profile).
VIEW_PROFILES = {
    "aeromovel": "aeromovel_twin.view:PROFILE",
    "antistall": "antistall_twin.view:PROFILE",
}

# Sweep hooks: graph name -> "module:Class"; Class(built_graph) before a sweep run, .result() -> dict
# merged into the run's row (twin_runtime.sweep; the anti-stall stability verdicts).
SWEEP_HOOKS = {
    "antistall": "antistall_twin.analysis.sweep_summary:AntistallSweepSummary",
}

setup(
    name=PACKAGE,
    version="0.1.0",
    description="Digital twins of the Aeromovel people mover and a jet-engine anti-stall valve system",
    license="Apache-2.0",
    python_requires=">=3.10",
    packages=find_packages(include=["twin_runtime*", "twin_numerics*", "twin_spec*", "aeromovel_twin*",
                                    "antistall_twin*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/layouts", glob("layouts/*.json")),
    ],
    # the synoptic page's files (HTML, JS, CSS, the vendored uPlot and its licence)
    package_data={"twin_runtime.views": ["assets/*"]},
    install_requires=[
        "numpy>=1.26",
        "scipy>=1.11",
        "numba>=0.59",
        "PyYAML>=6.0",
        "mcap>=1.1",
        "mcap-ros2-support>=0.5",
        "control>=0.9.4",
        "matplotlib>=3.6",
        "websockets>=13",
    ],
    extras_require={"test": ["pytest>=7", "pytest-xdist>=3.5", "rosbags>=0.9.20", "catkin_pkg>=1.0",
                             "hypothesis>=6.100"],
                    "sweep": ["dask[distributed]>=2023.1", "pyarrow>=12"],
                    # the Foxglove view (run --live, bag view; 50 MB installed: an extra);
                    # playwright drives the synoptic page in a browser in the tests
                    "views": ["foxglove-sdk>=0.30"],
                    "browser-test": ["playwright>=1.40"]},
    zip_safe=True,
    maintainer="pneumatic_twins developers",
    maintainer_email="pneumatic-twins@example.org",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [f"{name} = {target.split(':')[0]}:main" for name, target in NODES.items()]
        + ["pneumatic-twins = twin_runtime.cli:main",
           # ros2 launch ... composed:=true: every node of the graph in one process
           "composed_graph = twin_runtime.backends.rclpy_backend:composed_main"],
        "pneumatic_twins.nodes": [f"{name} = {target}" for name, target in NODES.items()],
        "pneumatic_twins.cli": [f"{name} = {target}" for name, target in CLI_PLUGINS.items()],
        "pneumatic_twins.sweep": [f"{name} = {target}" for name, target in SWEEP_HOOKS.items()],
        "pneumatic_twins.views": [f"{name} = {target}" for name, target in VIEW_PROFILES.items()],
    },
)
