"""Each src/<pkg>/package.xml declares what the package's Python code imports, so that rosdep on a
robot PC installs it: every top-level module imported anywhere under src/<pkg>/<pkg>/ (subpackages
included) or src/<pkg>/launch/, other than the standard library and the package itself, maps to a
ROS package or rosdep key listed as <depend> or <exec_depend>. A module without a rosdep key is
named in a package.xml comment instead. Optional imports (inside try/except ImportError, such as
control_msgs for the robot's action adapters) are declared too: the robot PC, where rosdep reads
these files, is where the optional parts run."""
import ast
import pathlib
import re
import sys
import xml.etree.ElementTree as ET

import pytest

from conftest import REPO

SRC = REPO / "src"

# Imported module -> the ROS package of the same name.
ROS_PACKAGES = {"rclpy", "launch", "launch_ros", "action_msgs", "builtin_interfaces", "control_msgs",
                "diagnostic_msgs", "geometry_msgs", "rcl_interfaces", "rosgraph_msgs", "sensor_msgs", "std_msgs",
                "std_srvs", "tf2_msgs", "trajectory_msgs", "ur_dashboard_msgs", "ur_msgs", "onrobot_gripper_msgs"}
# Imported module -> its rosdep key (ros/rosdistro rosdep/python.yaml; "-pip" keys install from PyPI).
ROSDEP_KEYS = {"numpy": "python3-numpy", "yaml": "python3-yaml", "cv2": "python3-opencv", "torch": "python3-torch",
               "matplotlib": "python3-matplotlib", "scipy": "python3-scipy", "pybullet": "python3-pybullet-pip",
               "pybullet_utils": "python3-pybullet-pip", "rosbags": "python3-rosbags-pip",
               "mcap_ros2": "mcap-ros2-support"}
# Imported module -> its PyPI name, for those rosdistro has no key for (requirements.txt pins them):
# the name must appear in a comment of the package.xml.
PYPI_ONLY = {"ruckig": "ruckig", "mcap": "mcap"}
DEPENDENCY_TAGS = ("depend", "exec_depend")


def package_dirs() -> list[pathlib.Path]:
    return sorted(path.parent for path in SRC.glob("*/package.xml"))


def python_files(package_dir: pathlib.Path) -> list[pathlib.Path]:
    """Every .py of the package's Python package (all subfolders) and of its launch/ folder."""
    files = []
    for folder in (package_dir / package_dir.name, package_dir / "launch"):
        if folder.is_dir():
            files += sorted(folder.rglob("*.py"))
    return files


def imported_modules(path: pathlib.Path) -> list[tuple[str, int]]:
    """(top-level module, line) of each absolute import in ``path``, in functions and try blocks too."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            found.extend((alias.name.split(".")[0], node.lineno) for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.module.split(".")[0], node.lineno))
    return sorted(found, key=lambda item: item[1])


def declared(package_xml: pathlib.Path) -> tuple[set[str], str]:
    """(keys in <depend>/<exec_depend>, the text of all XML comments) of a package.xml."""
    root = ET.parse(package_xml).getroot()
    keys = {element.text.strip() for tag in DEPENDENCY_TAGS for element in root.iter(tag) if element.text}
    comments = " ".join(re.findall(r"<!--(.*?)-->", package_xml.read_text(encoding="utf-8"), re.DOTALL))
    return keys, comments


def undeclared_imports(package_dir: pathlib.Path) -> list[str]:
    """One line per module that the package.xml does not account for: what to add, and where it is imported."""
    name = package_dir.name
    keys, comments = declared(package_dir / "package.xml")
    problems: dict[str, list[str]] = {}
    for path in python_files(package_dir):
        where = path.relative_to(package_dir).as_posix()
        for module, line in imported_modules(path):
            if module == name or module in sys.stdlib_module_names:
                continue
            if module in ROS_PACKAGES or module.startswith("vpg_"):
                key = module
            elif module in ROSDEP_KEYS:
                key = ROSDEP_KEYS[module]
            elif module in PYPI_ONLY:
                if not re.search(rf"(?<![\w-]){re.escape(PYPI_ONLY[module])}(?![\w-])", comments):
                    problem = (f"{module} (no rosdep key): name {PYPI_ONLY[module]} in the package.xml's comment "
                               f"on PyPI packages")
                    problems.setdefault(problem, []).append(f"{where}:{line}")
                continue
            else:
                problem = (f"{module} cannot be mapped to a package key: add it to ROS_PACKAGES, ROSDEP_KEYS or "
                           f"PYPI_ONLY in {pathlib.Path(__file__).name}")
                problems.setdefault(problem, []).append(f"{where}:{line}")
                continue
            if key not in keys:
                problems.setdefault(f"{module}: add <exec_depend>{key}</exec_depend>", []).append(f"{where}:{line}")
    return [f"{problem} (imported at {', '.join(places[:4])}{', ...' if len(places) > 4 else ''})"
            for problem, places in problems.items()]


@pytest.mark.parametrize("package_dir", package_dirs(), ids=lambda path: path.name)
def test_every_import_is_declared_in_package_xml(package_dir):
    problems = undeclared_imports(package_dir)
    assert not problems, f"{package_dir.name}/package.xml misses what its code imports:\n  " + "\n  ".join(problems)


def test_the_walk_reaches_launch_files():
    # Subpackages are walked too: see the probe package below.
    seen = {path.relative_to(SRC).as_posix() for package_dir in package_dirs() for path in python_files(package_dir)}
    assert "vpg_bringup/launch/vpg_graph.launch.py" in seen


def test_declared_vpg_dependencies_are_packages_of_this_repository():
    ours = {path.name for path in package_dirs()}
    for package_dir in package_dirs():
        keys, _ = declared(package_dir / "package.xml")
        assert {k for k in keys if k.startswith("vpg_")} <= ours - {package_dir.name}, package_dir.name


def test_the_check_finds_undeclared_optional_and_unknown_imports(tmp_path):
    package = tmp_path / "vpg_probe"
    (package / "vpg_probe" / "sub").mkdir(parents=True)
    (package / "package.xml").write_text(
        '<?xml version="1.0"?>\n<package format="3"><name>vpg_probe</name>\n'
        "  <exec_depend>python3-numpy</exec_depend>\n  <!-- from PyPI (no rosdep keys): mcap -->\n</package>\n")
    (package / "vpg_probe" / "__init__.py").write_text("import json\nimport numpy\nfrom . import sub\n")
    (package / "vpg_probe" / "sub" / "deep.py").write_text(
        "import vpg_probe.sub\nimport mcap\nimport ruckig\n\n"
        "def late():\n    from std_srvs.srv import Trigger\n    import not_a_known_module\n"
        "try:\n    import control_msgs\nexcept ImportError:\n    control_msgs = None\n")
    problems = undeclared_imports(package)
    assert len(problems) == 4, problems
    assert any(p.startswith("ruckig (no rosdep key): name ruckig") and "sub/deep.py:3" in p for p in problems)
    assert "std_srvs: add <exec_depend>std_srvs</exec_depend> (imported at vpg_probe/sub/deep.py:6)" in problems
    assert any(p.startswith("not_a_known_module cannot be mapped") for p in problems)
    assert "control_msgs: add <exec_depend>control_msgs</exec_depend> (imported at vpg_probe/sub/deep.py:9)" in problems
