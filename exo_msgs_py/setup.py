from setuptools import find_packages, setup

NAME = "exo_msgs_py"
setup(
    name=NAME,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{NAME}"]),
        (f"share/{NAME}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    description="Message layer of the exoskeleton interface-force suite",
    license="Apache-2.0",
)
