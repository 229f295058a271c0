#!/usr/bin/env bash
# Idempotent set-up of VPG-ROS on a fresh machine: venv on Python 3.11, pinned wheels,
# the fix of the ROS wheels' CMake paths, the build of vpg_interfaces (and of the upstream interface
# subsets ur_dashboard_msgs, control_msgs, tf2_msgs and onrobot_gripper_msgs), our Python packages.
# Each step is skipped when its inputs have not changed since it last succeeded.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
STAMPS="$VENV/.vpg-stamps"
PY_PACKAGES=(vpg_perception vpg_sim_bridge vpg_policy vpg_executor vpg_bringup)

say() { echo "[setup] $*"; }
fail() { echo "[setup] ERROR: $*" >&2; exit 1; }
# Missing inputs (a package without srv/ or action/) count as empty, not as an error.
digest() { { cat "$@" 2>/dev/null || true; } | sha256sum | cut -d' ' -f1; }
stamp_ok() { [[ -f "$STAMPS/$1" && "$(cat "$STAMPS/$1")" == "$2" ]]; }
stamp_set() { mkdir -p "$STAMPS"; echo "$2" > "$STAMPS/$1"; }

find_python() {
  for candidate in "${VPG_PYTHON:-}" python3.11 python3; do
    [[ -n "$candidate" ]] || continue
    if command -v "$candidate" >/dev/null 2>&1 &&
       "$candidate" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then
      command -v "$candidate"; return 0
    fi
  done
  return 1
}

if [[ ! -x "$VENV/bin/python" ]]; then
  PYTHON="$(find_python)" || fail "Python 3.11 not found (pybullet 3.2.7 has no wheel for 3.12+).
  Install it (Debian: apt-get install python3.11 python3.11-venv; or pyenv install 3.11) or point VPG_PYTHON at it."
  "$PYTHON" -c 'import venv, ensurepip' 2>/dev/null || fail "$PYTHON lacks venv/ensurepip: apt-get install python3.11-venv"
  say "creating virtual environment $VENV with $PYTHON"
  "$PYTHON" -m venv "$VENV"
fi
"$VENV/bin/python" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' ||
  fail "$VENV is not Python 3.11: remove it (rm -rf .venv) and run make setup again"

REQ_DIGEST="$(digest "$ROOT/requirements.txt")"
if ! stamp_ok requirements "$REQ_DIGEST"; then
  say "installing pinned wheels from requirements.txt (a few minutes on first run)"
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -r "$ROOT/requirements.txt" ||
    fail "pip could not install requirements.txt. Check the network to PyPI (pip config list shows the index) and retry: make setup"
  stamp_set requirements "$REQ_DIGEST"
else
  say "wheels up to date"
fi

# Builds the interface package src/<name> into the venv (C and Python type support; about 10 s),
# unless its definitions are unchanged since the last build (stamp <stamp>); <check> must import.
build_interfaces() {
  local name="$1" stamp="$2" check="$3"
  local build="$ROOT/build/$name" src="$ROOT/src/$name"
  local want
  want="$(digest "$src"/{CMakeLists.txt,package.xml} "$src"/{msg,srv,action}/*)-$REQ_DIGEST"
  if stamp_ok "$stamp" "$want"; then
    say "$name up to date"
    return 0
  fi
  command -v cc >/dev/null 2>&1 || command -v gcc >/dev/null 2>&1 ||
    fail "no C compiler: $name builds C type support. Install one (Debian: apt-get install build-essential)"
  command -v c++ >/dev/null 2>&1 || command -v g++ >/dev/null 2>&1 ||
    fail "no C++ compiler: install one (Debian: apt-get install build-essential)"
  "$VENV/bin/python" "$ROOT/scripts/fix_wheel_cmake_paths.py"
  say "building $name into the venv"
  rm -rf "$build"; mkdir -p "$build"
  export AMENT_PREFIX_PATH="$VENV" PATH="$VENV/bin:$PATH"
  if ! ( cd "$build" &&
         cmake "$src" -DCMAKE_INSTALL_PREFIX="$VENV" -DBUILD_TESTING=OFF \
               -DPython3_EXECUTABLE="$VENV/bin/python" > "$build/configure.log" 2>&1 &&
         cmake --build . -j "$(nproc)" > "$build/build.log" 2>&1 &&
         cmake --install . > "$build/install.log" 2>&1 ); then
    tail -n 30 "$build"/*.log >&2
    fail "building $name failed; the logs are in $build"
  fi
  "$VENV/bin/python" -c "$check" || fail "$name built but does not import; see $build/*.log"
  stamp_set "$stamp" "$want"
}

# Ours, then subsets of upstream packages that are not on PyPI, each identical to its upstream
# definitions so the type hashes match a robot PC's (their README says where they come from).
build_interfaces vpg_interfaces interfaces 'from vpg_interfaces.msg import Heightmap'
build_interfaces ur_dashboard_msgs ur_dashboard_msgs 'from ur_dashboard_msgs.msg import RobotMode, SafetyMode'
build_interfaces control_msgs control_msgs 'from control_msgs.action import FollowJointTrajectory, ParallelGripperCommand'
build_interfaces tf2_msgs tf2_msgs 'from tf2_msgs.msg import TFMessage'
build_interfaces onrobot_gripper_msgs onrobot_gripper_msgs 'from onrobot_gripper_msgs.msg import GripperState'
build_interfaces ur_msgs ur_msgs 'from ur_msgs.action import ToolContact'

PKG_DIGEST="$(digest "$ROOT"/src/*/setup.py "$ROOT"/src/*/setup.cfg "$ROOT"/src/*/package.xml "$ROOT"/src/*/csrc/*.c)"
# The compiled heightmap kernel lives in the source tree (editable install): rebuild if it is gone.
if ! stamp_ok packages "$PKG_DIGEST" ||
   ! "$VENV/bin/python" -c 'import vpg_perception._heightmap_kernel' 2>/dev/null; then
  say "installing our Python packages (editable)"
  args=()
  for pkg in "${PY_PACKAGES[@]}"; do args+=(-e "$ROOT/src/$pkg"); done
  # setuptools' editable backend warns at length about same-named folders; keep real errors only.
  if ! "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation \
         "${args[@]}" > "$STAMPS/packages.log" 2>&1; then
    cat "$STAMPS/packages.log" >&2
    fail "pip could not install the packages under src/"
  fi
  "$VENV/bin/python" -c 'import vpg_perception._heightmap_kernel' ||
    fail "vpg_perception's heightmap kernel did not build; see $STAMPS/packages.log"
  stamp_set packages "$PKG_DIGEST"
else
  say "packages up to date"
fi
mkdir -p "$ROOT/bags"
say "ready: $VENV (activate with: source .venv/bin/activate)"
