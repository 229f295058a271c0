"""Rewrite the build-machine interpreter paths that the ROS wheels bake into their CMake exports.

The ros-jazzy-* wheels were built under /opt/python/cp311-cp311; their exported
``*__rosidl_generator_pyExport.cmake`` files name that interpreter's Python and NumPy include
directories, which do not exist here, so building our own interface package fails to configure.
Run with the venv's interpreter; idempotent.
"""
import pathlib
import re
import sys
import sysconfig

import numpy

PYTHON_INCLUDE = re.compile(r"/opt/python/cp3\d+-cp3\d+/include/python3\.\d+")
NUMPY_INCLUDE = re.compile(
    r"/opt/python/cp3\d+-cp3\d+/lib/python3\.\d+/site-packages/numpy/(?:_core|core)/include")


def main() -> int:
    prefix = pathlib.Path(sys.prefix)
    python_include = sysconfig.get_paths()["include"]
    numpy_include = numpy.get_include()
    changed = 0
    for path in sorted(prefix.glob("share/*/cmake/*.cmake")):
        text = path.read_text()
        fixed = NUMPY_INCLUDE.sub(numpy_include, PYTHON_INCLUDE.sub(python_include, text))
        if fixed != text:
            path.write_text(fixed)
            changed += 1
    print(f"fix_wheel_cmake_paths: {changed} CMake export file(s) rewritten under {prefix}/share")
    return 0


if __name__ == "__main__":
    sys.exit(main())
