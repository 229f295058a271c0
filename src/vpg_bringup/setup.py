from setuptools import find_packages, setup

PACKAGE = "vpg_bringup"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", ["launch/vpg_graph.launch.py"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="VPG-ROS maintainers",
    maintainer_email="vpg-ros@example.com",
    description=open("package.xml").read().split("<description>")[1].split("</description>")[0],
    license="BSD-2-Clause",
    entry_points={
        "console_scripts": [
            "vpg=vpg_bringup.cli:main",
        ],
    },
)
