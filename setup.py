"""fmvnet_ros: ament_python package (colcon build) that pip installs as well."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "fmvnet_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    description="Real-time LiDAR semantic segmentation for ROS 2: SU++, KNNI, Fast FMVNet, NLA",
    license="Apache-2.0",
    python_requires=">=3.10",
    packages=find_packages(include=["fmvnet_core", "fmvnet_core.*", "fmvnet_ros", "fmvnet_ros.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"{PACKAGE}/resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.rviz")),
        (f"share/{PACKAGE}/config/datasets", glob("config/datasets/*.yaml")),
        (f"share/{PACKAGE}/config/train", glob("config/train/*.yaml")),
        (f"share/{PACKAGE}/launch", glob(f"{PACKAGE}/launch/*.launch.*")),
        (f"share/{PACKAGE}/models", glob("models/*.onnx") + glob("models/*.md")),
    ],
    # rclpy and the message packages come from the ROS distribution on a robot (colcon) and
    # from the PyPI wheels in the "ros" extra elsewhere; torch only for training and export.
    # numba compiles the per-point / per-pixel loops of SU++, KNNI and NLA (fmvnet_core.support.compiled).
    # onnxruntime >= 1.23 loads plugin execution providers; the OpenVINO one (wheels for x86-64
    # Linux and Windows only) runs a model several times faster than ONNX Runtime's own CPU kernels
    # in bf16 on CPUs with AMX (README, Latency), and the engine times it against them, so it comes
    # by default where it exists.
    install_requires=[
        "numpy", "numba", "onnxruntime>=1.23", "pyyaml", "mcap", "mcap-ros2-support", "rosbags>=0.11",
        # tqdm (progress bars) and Pillow (PNG images) for the commands; the node imports neither.
        "tqdm", "Pillow",
        "onnxruntime-ep-openvino; platform_machine == 'x86_64' and sys_platform == 'linux'",
    ],
    extras_require={
        "ros": ["ros-jazzy-rclpy[fastrtps]", "ros-jazzy-common-interfaces"],
        "train": ["torch>=2.4", "onnx"],
        # matplotlib: the charts of `fmvnet bench --png`.
        "plots": ["matplotlib"],
        # colcon: the tests build the package in a fresh colcon workspace, as a robot does;
        # ruff and mypy (with the PyYAML and tqdm stubs) are the static checks of .ci/run; matplotlib
        # for the tests of `fmvnet bench --png`; hypothesis generates the malformed clouds of the
        # fuzz suite (test/test_fuzz_cloud.py) and shrinks a failing one to its smallest form.
        "test": ["pytest", "colcon-common-extensions", "ruff>=0.17", "mypy>=2.4", "types-PyYAML", "types-tqdm", "matplotlib",
                 "hypothesis"],
    },
    zip_safe=True,
    entry_points={
        "console_scripts": [
            "fmvnet_node = fmvnet_ros.node:main",
            "fmvnet_lifecycle_node = fmvnet_ros.lifecycle_node:main",
            "fmvnet = fmvnet_ros.cli:main",
        ],
    },
)
