from setuptools import find_packages, setup

PACKAGE = "vpg_sim_bridge"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    # The VPG block set (meshes, test cases, frame fit, licence) and this project's packed test cases
    # (packed_cases/, scripts/make_packed_cases.py) are package data, so every install (pip, editable,
    # colcon) carries them beside objects.py; see vpg_objects/README.md.
    package_data={PACKAGE: ["py.typed", "vpg_objects/*.md", "vpg_objects/*.txt", "vpg_objects/*.json",
                            "vpg_objects/blocks/*.obj", "vpg_objects/test-cases/*.txt", "packed_cases/*.txt"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,  # the block set is read as plain files (objects_dir() is a folder)
    maintainer="VPG-ROS maintainers",
    maintainer_email="vpg-ros@example.com",
    description=open("package.xml").read().split("<description>")[1].split("</description>")[0],
    license="BSD-2-Clause",
    entry_points={
        "console_scripts": [
            "sim_node=vpg_sim_bridge.sim_node:main",
        ],
    },
)
