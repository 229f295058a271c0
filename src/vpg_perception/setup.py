from setuptools import Extension, find_packages, setup

PACKAGE = "vpg_perception"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    # The heightmap's per-pixel loop. -ffp-contract=off: no fused multiply-add, so its arithmetic
    # stays bit-identical to the NumPy version's (checked by tests/perception/test_heightmap_kernel.py).
    ext_modules=[Extension(f"{PACKAGE}._heightmap_kernel", ["csrc/heightmap_kernel.c"],
                           extra_compile_args=["-O3", "-ffp-contract=off", "-Wall"])],
    package_data={PACKAGE: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="VPG-ROS maintainers",
    maintainer_email="vpg-ros@example.com",
    description=open("package.xml").read().split("<description>")[1].split("</description>")[0],
    license="BSD-2-Clause",
    entry_points={
        "console_scripts": [
            "heightmap_node=vpg_perception.heightmap_node:main",
        ],
    },
)
