from glob import glob

from setuptools import find_packages, setup

NAME = "exo_nodes"
setup(
    name=NAME,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{NAME}"]),
        (f"share/{NAME}", ["package.xml"]),
        (f"share/{NAME}/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    description="rclpy nodes, player, recorder, launcher and the exo command",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "exo = exo_nodes.cli.main:main",
            "exo_player = exo_nodes.player:main",
            "exo_recorder = exo_nodes.recorder:main",
            "exo_kinematic_fitter = exo_nodes.kinematic_fitter:main",
            "exo_interface_estimator = exo_nodes.interface_estimator:main",
            "exo_lift_estimator = exo_nodes.lift_estimator:main",
            "exo_diagnosis = exo_nodes.diagnosis_node:main",
        ],
    },
)
