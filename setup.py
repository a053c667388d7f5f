"""ament_python package ssrl_ros (nodes) with its pure-Python core ssrl_core."""

from glob import glob

from setuptools import setup

PACKAGE = "ssrl_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=["ssrl_core", "ssrl_ros"],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ssrl maintainers",
    maintainer_email="maintainers@ssrl.invalid",
    description="Continual offline RL (SS-RL) for MuJoCo robots as ROS 2 nodes",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "sim_node = ssrl_ros.sim_node:main",
            "recorder_node = ssrl_ros.recorder_node:main",
            "learner_node = ssrl_ros.learner_node:main",
            "policy_node = ssrl_ros.policy_node:main",
            "evaluate = ssrl_ros.evaluate:main",
            "ssrl = ssrl_core.cli:main",
        ],
    },
)
