from glob import glob

from setuptools import find_packages, setup

NAME = "exo_core"
setup(
    name=NAME,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{NAME}"]),
        (f"share/{NAME}", ["package.xml"]),
        # The suite's YAML lives at the repository top; a colcon build installs it here.
        (f"share/{NAME}/config", glob("../../config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    description="Physics and numerics of the exoskeleton interface-force suite (no rclpy)",
    license="Apache-2.0",
)
