"""ament_python package kideepc_ros (colcon build, pip install . and pip install -e .)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "kideepc_ros"

setup(
    name=PACKAGE,
    version="0.3.7",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={"kideepc_ros": ["core/plants/models/*.xml", "view/layout.json"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/view", [f"{PACKAGE}/view/layout.json"]),
    ],
    python_requires=">=3.10",
    install_requires=[
        "ros-jazzy-rclpy",
        "ros-jazzy-common-interfaces",
        "ros-jazzy-rmw-fastrtps-cpp",
        "casadi>=3.6",
        "numpy",
        "numba",
        "mujoco>=3.1",
        "pyyaml",
        "mcap",
        "mcap-ros2-support",
        "rosbags>=0.10",
        "matplotlib",
        "tqdm",
    ],
    # wheel and a current setuptools let the install test build the package without
    # fetching build dependencies at test time.
    # view: kideepc view (its Foxglove WebSocket server); cluster: kideepc sweep --ray;
    # test installs both (and a WebSocket client) so CI exercises them.
    extras_require={"cluster": ["ray>=2.9"],
                    "view": ["foxglove-sdk>=0.30"],
                    "test": ["pytest", "ruff", "colcon-common-extensions", "colcon-ros",
                             "ros-jazzy-ament-package", "setuptools>=70", "wheel",
                             "foxglove-sdk>=0.30", "websockets", "ray>=2.9"]},
    zip_safe=True,
    maintainer="kideepc_ros maintainers",
    maintainer_email="maintainers@users.noreply.github.com",
    description="KiDeePC (kinematics-informed DeePC) controller, UGV simulator and tools "
                "for ROS 2 Jazzy",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "controller = kideepc_ros.nodes.controller:main",
            "ugv_sim = kideepc_ros.nodes.ugv_sim:main",
            "recorder = kideepc_ros.nodes.recorder:main",
            "replay = kideepc_ros.nodes.replay:main",
            "sim_clock = kideepc_ros.nodes.sim_clock:main",
            "kideepc = kideepc_ros.cli:main",
        ],
    },
)
