"""The repository carries the VPG block set: the vendored copy is the upstream data, installs carry
it, the simulated cell loads its scenes from it with no other copy reachable, and no product file
names a path outside the repository."""
import json
import os
import pathlib
import re
import shutil
import subprocess
import sys
import textwrap
import zipfile

import pytest

from conftest import REPO, SHARED, VPG_OBJECTS
from vpg_sim_bridge.objects import VENDORED_OBJECTS_DIR, objects_dir
from vpg_sim_bridge.test_cases import resolve_test_case, test_cases_dir, upstream_test_cases

PACKAGE_SRC = REPO / "src" / "vpg_sim_bridge"
# The vendored README is this project's own text (origin, licence, frame-fit note), not a copy.
OWN_FILES = {"README.md"}


def data_files(folder: pathlib.Path) -> set[str]:
    return {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()} - OWN_FILES


def test_vendored_folder_is_the_package_data_folder():
    assert VENDORED_OBJECTS_DIR == PACKAGE_SRC / "vpg_sim_bridge" / "vpg_objects"
    files = data_files(VENDORED_OBJECTS_DIR)
    assert {f"blocks/{m}" for m in ("0.obj", "1.obj", "2.obj", "3.obj", "4.obj", "6.obj", "7.obj", "8.obj")} <= files
    assert {f"test-cases/test-10-obj-{i:02d}.txt" for i in range(11)} <= files
    assert {"test_case_frame_fit.json", "test_cases_summary.txt", "LICENSE-vpg-BSD-2-Clause.txt"} <= files
    readme = (VENDORED_OBJECTS_DIR / "README.md").read_text()
    assert "github.com/andyzeng/visual-pushing-grasping" in readme and "BSD 2-Clause" in readme
    assert "Andy Zeng" in (VENDORED_OBJECTS_DIR / "LICENSE-vpg-BSD-2-Clause.txt").read_text()


@pytest.mark.skipif(not VPG_OBJECTS.is_dir(), reason=f"{VPG_OBJECTS} (the reference copy) is not on this machine")
def test_vendored_files_are_byte_identical_to_the_reference_copy():
    ours, reference = data_files(VENDORED_OBJECTS_DIR), data_files(VPG_OBJECTS)
    assert ours == reference, f"only vendored: {sorted(ours - reference)}; only reference: {sorted(reference - ours)}"
    differing = [name for name in sorted(ours)
                 if (VENDORED_OBJECTS_DIR / name).read_bytes() != (VPG_OBJECTS / name).read_bytes()]
    assert not differing, f"vendored files differ from {VPG_OBJECTS}: {differing}"


def test_objects_dir_defaults_to_the_vendored_folder_and_env_overrides_it(monkeypatch, tmp_path):
    monkeypatch.delenv("VPG_OBJECTS_DIR", raising=False)
    assert objects_dir() == VENDORED_OBJECTS_DIR
    assert test_cases_dir() == VENDORED_OBJECTS_DIR / "test-cases"
    assert len(upstream_test_cases()) == 11

    copy = tmp_path / "objects"
    shutil.copytree(VENDORED_OBJECTS_DIR, copy)
    monkeypatch.setenv("VPG_OBJECTS_DIR", str(copy))
    assert objects_dir() == copy and test_cases_dir() == copy / "test-cases"

    monkeypatch.setenv("VPG_OBJECTS_DIR", str(tmp_path / "empty"))
    with pytest.raises(FileNotFoundError, match="VPG_OBJECTS_DIR=.*empty.*unset it"):
        objects_dir()


def test_test_case_names_resolve_against_the_shipped_folder(monkeypatch, tmp_path):
    monkeypatch.delenv("VPG_OBJECTS_DIR", raising=False)
    expected = test_cases_dir() / "test-10-obj-00.txt"
    assert resolve_test_case("test-10-obj-00.txt") == expected
    assert resolve_test_case("test-10-obj-00") == expected
    assert resolve_test_case(str(expected)) == expected
    # A file of the same name in the working directory is what a relative name means.
    monkeypatch.chdir(tmp_path)
    (tmp_path / "test-10-obj-00.txt").write_text("4.obj 0.35 0.63 0.31 -0.5 0.0 0.025 0 0 0\n")
    assert resolve_test_case("test-10-obj-00.txt") == pathlib.Path("test-10-obj-00.txt")
    with pytest.raises(FileNotFoundError, match=r"test-10-obj-99\.txt not found.*test-cases"):
        resolve_test_case("test-10-obj-99.txt")
    # A path that names a folder is never re-pointed at the shipped cases.
    with pytest.raises(FileNotFoundError, match="not found"):
        resolve_test_case(tmp_path / "elsewhere" / "test-10-obj-01.txt")


SCENE_SCRIPT = textwrap.dedent("""
    import json, pathlib, sys
    shared = pathlib.Path(sys.argv[1]).resolve()
    opened = []

    def audit(event, args):
        # Every file Python opens (builtins.open, os.open), to prove none is under the reference copy.
        if event == "open" and isinstance(args[0], (str, bytes, pathlib.Path)):
            path = pathlib.Path(args[0].decode() if isinstance(args[0], bytes) else args[0])
            if path.is_absolute() and shared in (path, *path.parents):
                opened.append(str(path))

    sys.addaudithook(audit)
    from vpg_bringup.inprocess.cell import InProcessCell
    from vpg_sim_bridge.objects import cache_dir, objects_dir
    from vpg_sim_bridge.test_cases import test_cases_dir

    # As the demo picks its cases: the test-case folder, listed.
    case = sorted(test_cases_dir().glob("*.txt"))[0]
    with InProcessCell(restart_clock=True) as cell:
        from_path = cell.reset(0, str(case), 0)
        by_name = cell.reset(0, "test-10-obj-00.txt", 0)
        dropped = cell.reset(5, "", 3)
        left = cell.objects_left()
    print(json.dumps({"objects_dir": str(objects_dir().resolve()), "case": case.name, "from_path": from_path,
                      "by_name": by_name, "dropped": dropped, "left": left, "cache": str(cache_dir()),
                      "opened_shared": opened}))
""")


@pytest.mark.slow
def test_scenes_load_from_the_vendored_data_alone(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in {"VPG_OBJECTS_DIR", "VPG_CONFIG_DIR"}}
    env.update(HOME=str(tmp_path / "home"), XDG_CACHE_HOME=str(tmp_path / "cache"))
    work = tmp_path / "cwd"
    work.mkdir()
    out = subprocess.run([sys.executable, "-c", SCENE_SCRIPT, str(SHARED)], cwd=work, env=env,
                         capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert pathlib.Path(result["objects_dir"]) == VENDORED_OBJECTS_DIR.resolve()
    assert (REPO / "src").resolve() in pathlib.Path(result["objects_dir"]).parents
    assert result["case"] == "test-10-obj-00.txt"
    assert result["from_path"] == result["by_name"] == 4  # test_cases_summary.txt: N_in=4
    assert result["dropped"] == result["left"] >= 4
    assert pathlib.Path(result["cache"]) == tmp_path / "cache" / "vpg_sim_bridge"
    assert (tmp_path / "cache" / "vpg_sim_bridge" / "LICENSE-vpg-BSD-2-Clause.txt").is_file()
    assert result["opened_shared"] == [], f"files opened under {SHARED}: {result['opened_shared']}"


@pytest.mark.slow
def test_a_built_wheel_carries_the_block_set(tmp_path):
    # Built from a copy, so the build leaves no build/ or egg-info in the source tree.
    source = tmp_path / "vpg_sim_bridge"
    shutil.copytree(PACKAGE_SRC, source, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    out = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index",
                          "-w", str(tmp_path / "dist"), str(source)], capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    (wheel,) = (tmp_path / "dist").glob("vpg_sim_bridge-*.whl")
    prefix = "vpg_sim_bridge/vpg_objects/"
    with zipfile.ZipFile(wheel) as archive:
        carried = {name.removeprefix(prefix) for name in archive.namelist() if name.startswith(prefix)}
        for name in sorted(carried):
            assert archive.read(prefix + name) == (VENDORED_OBJECTS_DIR / name).read_bytes(), name
    assert carried == data_files(VENDORED_OBJECTS_DIR) | OWN_FILES


# Paths outside the repository: the reference copy beside it, this machine's work tree, or a
# pathlib join that climbs to a "shared" folder.
FORBIDDEN = (re.compile(r"\.\./shared"), re.compile(r"/work/"), re.compile(r"""/\s*["']shared["']"""))
PRODUCT = ("src", "config", "scripts", "Makefile")
SKIP_DIRS = {"__pycache__", "build", "install", "log"}


def product_files():
    for entry in PRODUCT:
        root = REPO / entry
        if root.is_file():
            yield root
            continue
        for path in sorted(root.rglob("*")):
            if path.is_file() and not SKIP_DIRS & set(path.relative_to(REPO).parts) \
                    and not any(part.endswith(".egg-info") for part in path.parts):
                yield path


def test_product_files_name_no_path_outside_the_repository():
    offending = []
    for path in product_files():
        raw = path.read_bytes()
        if b"\0" in raw:
            continue  # compiled extension modules, images
        try:
            text = raw.decode()
        except UnicodeDecodeError:
            continue
        for number, line in enumerate(text.splitlines(), 1):
            if any(pattern.search(line) for pattern in FORBIDDEN):
                offending.append(f"{path.relative_to(REPO)}:{number}: {line.strip()}")
    assert not offending, "product files name paths outside the repository:\n" + "\n".join(offending)
